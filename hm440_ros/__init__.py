"""ROS 2 plumbing shared by the four nodes: parameters, QoS, message conversion,
health reporting on /diagnostics, the executor, stamp pairing (pairing.py, no rclpy), the
process entry point and a node's life under a launcher (lifetime.py, exit_codes.py: no
rclpy, so the launcher reads them without loading ROS). Imports rclpy and, of the physics
package, its wire contract (hm440_sim.topics) and the parameter loader (hm440_sim.config)
only. What the launcher and every node agree on by name lives here, rclpy-free."""

OVERRIDES_PARAMETER = "params_overrides"      # a node's NAME=VALUE overrides of its parameter tree
