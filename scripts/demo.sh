#!/usr/bin/env bash
# The main job on its embedded default: sets up, builds, replays recordings/demo.mcap through the
# demo dataflow (configs/demo.yml) and records what comes out under out/.
set -euo pipefail
source "$(dirname "${BASH_SOURCE[0]}")/env.sh"
cd "$GAZE2ACT_ROOT"
"$GAZE2ACT_ROOT/scripts/setup.sh"

mkdir -p out
rm -f out/demo-output.mcap
echo "[demo] dora run configs/demo.yml (replaying recordings/demo.mcap)"
dora run configs/demo.yml --stop-after 120s
bin/gaze2act recording info out/demo-output.mcap
bin/gaze2act recording frames out/demo-output.mcap robot_image out/frames/robot_image 2>/dev/null
echo
echo "[demo] outputs:"
echo "  out/demo-output.mcap        everything the dataflow produced (opens in Foxglove)"
echo "  out/frames/robot_image/     the robot camera frames as PNG"
