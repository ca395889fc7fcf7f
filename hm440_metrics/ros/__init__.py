"""Recording, playback and shift scoring as ROS 2 nodes (adapters around bag, shifts, quality)."""
