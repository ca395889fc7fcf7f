"""The TCU as a ROS 2 node (a thin adapter around a registered shift controller)."""
