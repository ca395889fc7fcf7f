"""The observer as a ROS 2 node (a thin adapter around a registered torque estimator)."""
