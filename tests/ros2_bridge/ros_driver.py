"""A ROS 2 node in its own process: /cmd_vel at 20 Hz until killed.

python -m tests.ros2_bridge.ros_driver DOMAIN V OMEGA (the types from rosbags' ROS 2 definitions).
"""

from __future__ import annotations

import sys
import time

from tests.ros2_bridge.ros_peer import RosPeer, ros_type


def main() -> None:
    domain, v, w = int(sys.argv[1]), float(sys.argv[2]), float(sys.argv[3])
    peer = RosPeer(domain)
    twist, vec = ros_type("geometry_msgs/msg/Twist"), ros_type("geometry_msgs/msg/Vector3")
    pub = peer.publisher("/cmd_vel", "geometry_msgs/msg/Twist")
    print("DRIVING", flush=True)
    while True:
        pub.write(twist(linear=vec(x=v), angular=vec(z=w)))
        time.sleep(0.05)


if __name__ == "__main__":
    main()
