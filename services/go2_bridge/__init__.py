"""Go2 bridge: the real robot's low-level DDS interface (rt/lowcmd, rt/lowstate) on the stack's
topics (go2/low_cmd, go2/low_state, go2/base_state, teleop/command), and the state estimator.

``core/`` is pure (IDL types, layouts, CRC, motor map, remote decoding, safety, estimator);
``dds.py`` is the Cyclone DDS I/O; ``fake_robot.py`` a fake Go2 for tests; ``node.py`` the node.
"""
