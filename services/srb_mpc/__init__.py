"""srb_mpc: the single-rigid-body NMPC (paper Sec. IV), 60 Hz: planner/cmd_vel -> loco/plan.

Core (pure): ``core.gait`` (trot scheduler, contact schedule, Raibert footholds, swing
trajectories; shared with the WBC), ``core.srb_model`` (SRB dynamics), ``core.mpc``
(``SRBNMPC`` RTI-SQP with proxsuite, ``IpoptSRB`` baseline), ``core.planner``
(``SRBPlanner.step`` -> ``PlanData``), ``core.plan`` (the plan types), ``core.plan_msg``
(``PlanData`` <-> ``LocoPlan``), ``core.factory`` (``make_planner`` on go2_model).
Node: ``node.SrbMpcNode``; CLI: ``python -m services.srb_mpc --help``. See README.md and docs/locomotion.md.
"""
