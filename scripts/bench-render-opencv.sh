#!/usr/bin/env bash
# Side-by-side timing of the prompt renderer: `gaze2act bench render` (Rust, in process) against the
# same prompt drawn with OpenCV-Python (scripts/bench_render_opencv.py) on the identical case.
#   scripts/bench-render-opencv.sh [ITERS] [MODE]     defaults: 500 contour+heatmap
# Installs opencv-python-headless and numpy into $GAZE2ACT_DEPS/python-bench once (pip --target,
# stamp file), builds/uses the release `gaze2act`, prints both JSON lines and the speed ratio.
set -euo pipefail
source "$(dirname "${BASH_SOURCE[0]}")/env.sh"
cd "$GAZE2ACT_ROOT"

ITERS="${1:-500}"
MODE="${2:-contour+heatmap}"
log() { printf '\033[1m[bench-render]\033[0m %s\n' "$*" >&2; }

# --- Python side: OpenCV + numpy, project-owned, installed once -----------------------------
PYBENCH="$GAZE2ACT_DEPS/python-bench"
PY_REQUIREMENTS=("opencv-python-headless==5.1.0.95" "numpy==2.4.6")
stamp="$PYBENCH/.gaze2act-installed"
want="${PY_REQUIREMENTS[*]}"
if [ "$(cat "$stamp" 2>/dev/null)" != "$want" ]; then
  log "installing ${want} into $PYBENCH"
  # pip --target does not merge into an existing directory: install fresh, then swap it in.
  fresh="$PYBENCH.new.$$"
  rm -rf "$fresh"
  python3 -m pip install --quiet --disable-pip-version-check --target "$fresh" "${PY_REQUIREMENTS[@]}"
  echo "$want" > "$fresh/.gaze2act-installed"
  rm -rf "$PYBENCH"
  mv "$fresh" "$PYBENCH"
fi

# --- Rust side ---------------------------------------------------------------------------------
# GAZE2ACT_BIN picks a binary; otherwise build this tree (a no-op when up to date) and use the
# result. bin/gaze2act links into the same target dir, which other clones may rebuild.
if [ -n "${GAZE2ACT_BIN:-}" ]; then
  GAZE2ACT="$GAZE2ACT_BIN"
else
  log "building gaze2act (release)"
  cargo build --release --workspace --bins --quiet
  GAZE2ACT="$CARGO_TARGET_DIR/release/gaze2act"
fi
"$GAZE2ACT" bench render --help >/dev/null 2>&1 \
  || { echo "$GAZE2ACT has no \`bench render\`: build this tree or set GAZE2ACT_BIN" >&2; exit 1; }

CASE="$(mktemp -d "${TMPDIR:-/tmp}/gaze2act-render-case.XXXXXX")"
trap 'rm -rf "$CASE"' EXIT

log "machine: $(grep -m1 'model name' /proc/cpuinfo | cut -d: -f2- | sed 's/^ //'), $(nproc) cores"
rust_line="$("$GAZE2ACT" bench render --iters "$ITERS" --mode "$MODE" --save-case "$CASE")"
py_line="$(PYTHONPATH="$PYBENCH" python3 scripts/bench_render_opencv.py "$CASE")"

echo "$rust_line"
echo "$py_line"
python3 - "$rust_line" "$py_line" <<'PY'
import json, sys
rust, py = (json.loads(a) for a in sys.argv[1:3])
print(f"speed ratio (OpenCV-Python median / Rust median): {py['median_ms'] / rust['median_ms']:.1f}x")
PY
