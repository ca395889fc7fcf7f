"""ROS 2 plumbing shared by the four nodes: parameters, QoS, message conversion,
health reporting on /diagnostics, the process entry point. Imports rclpy and the
physics package's wire contract (hm440_sim.topics) only."""
