"""wbc: the whole-body QP (paper Sec. IV), 500 Hz: loco/plan + go2/low_state + go2/base_state -> go2/low_cmd.

Core (pure): ``core.dynamics`` (Pinocchio terms), ``core.qp`` (``build_wbc_qp``,
``ProxsuiteWBCSolver``, ``OsqpWBCSolver`` baseline), ``core.controller``
(``WholeBodyController.compute`` -> ``JointCommand``), ``core.command`` (``JointCommand``,
``LowCmd``), ``core.factory`` (``make_wbc`` on go2_model). Node: ``node.WbcNode``; CLI:
``python -m services.wbc --help``. See README.md and docs/locomotion.md.
"""
