"""The plant as a ROS 2 node (a thin adapter around hm440_sim.powertrain)."""
