#!/usr/bin/env bash
# The main job on its embedded default: sets up, builds, replays recordings/demo.mcap through the
# demo dataflow (configs/demo.yml: replayer → grounding → mask-tracker → prompt-renderer →
# policy → g1-actuator → Unitree DDS → g1-sim, and the recorder) and leaves under out/ the
# recording plus a report a person can look at, ending with one summary line.
# The policy runs the shipped checkpoint, models/sim-reach (configs/train-sim-reach.yml).
set -euo pipefail
source "$(dirname "${BASH_SOURCE[0]}")/env.sh"
cd "$GAZE2ACT_ROOT"
"$GAZE2ACT_ROOT/scripts/setup.sh"

CHECKPOINT=models/sim-reach/checkpoint
[ -s "$CHECKPOINT/weights.safetensors" ] || {
  echo "[demo] $CHECKPOINT is missing: it ships with the repository; make it again with" >&2
  echo "       bin/gaze2act train --config configs/train-sim-reach.yml --out models/sim-reach" >&2
  exit 1
}
mkdir -p out
rm -f out/demo-output.mcap
started=$SECONDS
echo "[demo] dora run configs/demo.yml (replaying recordings/demo.mcap; ends by itself, ~1 min)"
dora run configs/demo.yml --stop-after 240s
echo "[demo] the dataflow ran for $((SECONDS - started)) s"
bin/gaze2act recording info out/demo-output.mcap
rm -rf out/report out/frames/prompted_image
mkdir -p out/report
bin/gaze2act recording report out/demo-output.mcap --out out/report \
  --scene configs/sim/scene-default.yml | tee out/report/stdout.txt
bin/gaze2act recording frames out/demo-output.mcap prompted_image out/frames/prompted_image >/dev/null
echo
echo "[demo] outputs:"
echo "  out/demo-output.mcap                  everything the dataflow produced (opens in Foxglove)"
echo "  out/report/summary.md, summary.json   per trigger: fixation, chosen target, whether it is the"
echo "                                        gazed object; tracking; the policy's chunks, what the"
echo "                                        actuator and the simulated G1 took, how close the hands came"
echo "  out/report/trigger-<i>-<keyword>-ego.png    the ego frame with the gaze fixation ringed"
echo "  out/report/trigger-<i>-<keyword>-robot.png  the robot frame with the prompt, shortly after"
echo "  out/frames/prompted_image/            every prompted robot frame as PNG"
echo
echo "[demo] $(grep '^summary: ' out/report/stdout.txt | tail -1)"
