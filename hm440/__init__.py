"""hm440 -- the application: command line, launcher, in-process stack, ROS-free closed
loop, bench, replay, reports and figures. The only code that imports across the
four packages (docs/architecture.md)."""
