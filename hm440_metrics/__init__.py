"""hm440 metrics: recording (rosbag2-compatible MCAP bags) and shift-quality tools."""
