#!/usr/bin/env bash
# The paper's experiment over ROS 2 with the PyPI wheels (no `ros2` command line needed):
# the simulated robot and the controller node in two processes, the controller driven
# through its lifecycle. Outputs (log.csv, metrics.json, latency.json) go to ${OUT}.
set -euo pipefail
OUT=${OUT:-runs/ros2}
HERE=$(cd "$(dirname "$0")" && pwd)
export ROS_DOMAIN_ID=${ROS_DOMAIN_ID:-42}
export ROS_AUTOMATIC_DISCOVERY_RANGE=${ROS_AUTOMATIC_DISCOVERY_RANGE:-LOCALHOST}
mkdir -p "$OUT"

cdpr-follow ros2 sim --ros-args --params-file "$HERE/robot.yaml" -p "out_dir:=$OUT" &
SIM=$!
cdpr-follow ros2 controller --ros-args --params-file "$HERE/robot.yaml" \
    -p "latency_report:=$OUT/latency.json" &
CTL=$!
trap 'kill -TERM $CTL $SIM 2>/dev/null || true' EXIT

# nothing moves until the controller is configured and activated
cdpr-follow ros2 lifecycle /cdpr_follow_controller configure activate --timeout 30
wait $SIM                      # the run ends after the scenario's 26 s
cdpr-follow ros2 lifecycle /cdpr_follow_controller deactivate   # ramp to zero
kill -TERM $CTL; wait $CTL || true
cat "$OUT/latency.json"
