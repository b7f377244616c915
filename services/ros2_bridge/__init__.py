"""ROS 2 bridge: the stack's topics as ROS 2 DDS topics (cyclonedds), ROS 2 operator inputs and goals in."""
