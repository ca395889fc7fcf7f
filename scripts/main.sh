#!/usr/bin/env bash
# The main job: the full stack as four separate processes (plant, TCU, observer,
# metrics) on drive-wot -- the chapter-5 wide-open-throttle start with PID shifts
# 1->2->3->4 from the shift schedule. Writes the bag under bags/, trace.csv,
# summary.json and the figures under out/, and prints the shift-quality table.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh
export ROS_AUTOMATIC_DISCOVERY_RANGE="${ROS_AUTOMATIC_DISCOVERY_RANGE:-LOCALHOST}"
.venv/bin/hm440 launch drive-wot "$@"
