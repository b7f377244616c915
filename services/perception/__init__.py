"""Perception: KISS-ICP LiDAR odometry and open3d obstacle detection.

``core/`` is pure (no zenoh, no clocks); ``node.py`` puts it on the runtime.
"""
