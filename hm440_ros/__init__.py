"""ROS 2 plumbing shared by the four nodes: parameters, QoS, message conversion,
health reporting on /diagnostics, stamp pairing (pairing.py, no rclpy), the process
entry point. Imports rclpy and, of the physics package, its wire contract
(hm440_sim.topics) and the parameter loader (hm440_sim.config) only."""
