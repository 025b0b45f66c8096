#!/usr/bin/env bash
# The main job on its embedded default: sets up, builds, replays recordings/demo.mcap through the
# demo dataflow (configs/demo.yml: replayer → grounding → mask-tracker → prompt-renderer →
# policy → g1-actuator → Unitree DDS → g1-sim, and the recorder) and leaves under out/ the
# recording plus a report a person can look at. The policy's checkpoint is trained once on the
# simulated ambiguous-target task (a few minutes on a CPU) and kept in out/sim-reach.
set -euo pipefail
source "$(dirname "${BASH_SOURCE[0]}")/env.sh"
cd "$GAZE2ACT_ROOT"
"$GAZE2ACT_ROOT/scripts/setup.sh"

mkdir -p out
if [ ! -s out/sim-reach/checkpoint/weights.safetensors ]; then
  echo "[demo] training the policy once on the simulated task (configs/train-sim-reach.yml → out/sim-reach)"
  bin/gaze2act train --config configs/train-sim-reach.yml --out out/sim-reach
fi
rm -f out/demo-output.mcap
echo "[demo] dora run configs/demo.yml (replaying recordings/demo.mcap)"
dora run configs/demo.yml --stop-after 120s
bin/gaze2act recording info out/demo-output.mcap
rm -rf out/report
bin/gaze2act recording report out/demo-output.mcap --out out/report
bin/gaze2act recording frames out/demo-output.mcap prompted_image out/frames/prompted_image 2>/dev/null
echo
echo "[demo] outputs:"
echo "  out/demo-output.mcap                  everything the dataflow produced (opens in Foxglove)"
echo "  out/report/summary.md, summary.json   per trigger: fixation, chosen target, score, margin,"
echo "                                        status, match with the ground truth; per slot tracking"
echo "  out/report/trigger-<i>-<keyword>-ego.png    the ego frame with the gaze fixation ringed"
echo "  out/report/trigger-<i>-<keyword>-robot.png  the robot frame with the prompt, shortly after"
echo "  out/frames/prompted_image/            every prompted robot frame as PNG"
echo "  action_chunk, robot_state, sim_robot_state in the recording: the policy's chunks, the joints"
echo "                                        the actuator read back over DDS, and g1-sim's own"
