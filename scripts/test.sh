#!/usr/bin/env bash
# Sets up the machine (idempotent) and runs every test: unit, integration, dataflow (`dora run`).
set -euo pipefail
source "$(dirname "${BASH_SOURCE[0]}")/env.sh"
cd "$GAZE2ACT_ROOT"
"$GAZE2ACT_ROOT/scripts/setup.sh"

echo "[test] dora validate"
for f in dataflow.yml configs/*.yml; do
  # Only dataflows (a top-level `nodes:` key); configs/perception.yml is a stage config.
  grep -q '^nodes:' "$f" || continue
  dora validate --offline "$f" >/dev/null || { echo "dora validate failed for $f" >&2; exit 1; }
done
echo "[test] cargo test"
cargo test --release --workspace
echo "[test] grounding accuracy gate"
"$GAZE2ACT_ROOT/scripts/accuracy-gate.sh"
