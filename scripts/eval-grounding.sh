#!/usr/bin/env bash
# Evaluates cross-view gaze grounding on every suite: eval cases -> ground --batch -> eval score.
#
#   ./scripts/eval-grounding.sh [OUT_DIR]
#
# OUT_DIR (default $XDG_CACHE_HOME/gaze2act/eval, i.e. ~/.cache/gaze2act/eval) gets one folder per
# suite: object-level/, part-level/ (simulated, configs/eval/<suite>.yml; any other file there,
# e.g. object-level-rotations, can be named in EVAL_SUITES), stereo/ (the Middlebury pair set up
# by scripts/setup.sh) and homography/ (every Aria RGB frame in ../shared/fixtures/aria/frames or
# $GAZE2ACT_DEPS/shared/fixtures/aria/frames, plus the Middlebury left image, warped by known
# homographies). Cases are generated once and reused while their cases.jsonl exists
# (EVAL_REGEN=1 regenerates); `ground` answers are wiped and recomputed every run.
# Environment:
#   GROUND_CONFIG   grounding config passed to `ground --config` (default: ground's built-in)
#   GROUND_BIN      the gaze2act binary that runs `ground` (default bin/gaze2act; e.g. to compare
#                   two builds on the same cases)
#   EVAL_BIN        the gaze2act binary that runs `eval cases|score` (default bin/gaze2act)
#   EVAL_SUITES     which suites (default "object-level part-level stereo homography")
#   EVAL_LIMIT      generate at most this many cases per simulated suite (quick runs)
#   EVAL_JSON=1     also write OUT_DIR/<suite>/score.json
# Prints each suite's score table; exits non-zero when a step fails (not on low accuracy).
set -euo pipefail
source "$(dirname "${BASH_SOURCE[0]}")/env.sh"
cd "$GAZE2ACT_ROOT"

OUT="${1:-${XDG_CACHE_HOME:-$HOME/.cache}/gaze2act/eval}"
SUITES="${EVAL_SUITES:-object-level part-level stereo homography}"
G2A="${EVAL_BIN:-$GAZE2ACT_ROOT/bin/gaze2act}"
GROUND="${GROUND_BIN:-$G2A}"
[ -x "$G2A" ] || { echo "$G2A missing: run ./scripts/setup.sh" >&2; exit 1; }

log() { printf '\033[1m[eval]\033[0m %s\n' "$*" >&2; }

for suite in $SUITES; do
  dir="$OUT/$suite"
  # Simulated cases made before they carried each view's camera geometry are remade.
  stale=0
  case "$suite" in stereo | homography) ;; *)
    [ -s "$dir/cases.jsonl" ] && ! grep -q '"ego_camera"' "$dir/cases.jsonl" && stale=1 ;;
  esac
  if [ "${EVAL_REGEN:-0}" = 1 ] || [ ! -s "$dir/cases.jsonl" ] || [ "$stale" = 1 ]; then
    rm -rf "$dir"
    if [ "$suite" = stereo ]; then
      log "$suite: generating cases"
      "$G2A" eval cases --stereo "$GAZE2ACT_DEPS/fixtures/middlebury" --out "$dir" --points 100 --seed 0
    elif [ "$suite" = homography ]; then
      photos=()
      for frames in "$GAZE2ACT_ROOT/../shared/fixtures/aria/frames" "$GAZE2ACT_DEPS/shared/fixtures/aria/frames"; do
        if compgen -G "$frames/*.png" > /dev/null; then
          photos=("$frames"/*.png)
          break
        fi
      done
      [ ${#photos[@]} -gt 0 ] || log "$suite: no Aria frames found; using the Middlebury image only"
      photos+=("$GAZE2ACT_DEPS/fixtures/middlebury/motorcycle_left.png")
      log "$suite: generating cases from ${#photos[@]} photos"
      "$G2A" eval cases --homography "${photos[@]}" --out "$dir" --seed 0
    else
      log "$suite: generating cases from configs/eval/$suite.yml"
      "$G2A" eval cases --suite "configs/eval/$suite.yml" --out "$dir" ${EVAL_LIMIT:+--limit "$EVAL_LIMIT"}
    fi
  else
    log "$suite: reusing $dir/cases.jsonl (EVAL_REGEN=1 to regenerate)"
  fi
  rm -rf "$dir/pred"
  mkdir -p "$dir/pred"
  log "$suite: ground --batch"
  started=$(date +%s%N)
  # A failing `ground` still leaves the outputs it wrote; the scorer names the missing ones.
  if ! "$GROUND" ground --batch "$dir/cases.jsonl" ${GROUND_CONFIG:+--config "$GROUND_CONFIG"}; then
    log "$suite: ground --batch exited non-zero; scoring what it wrote"
  fi
  log "$suite: ground took $(( ($(date +%s%N) - started) / 1000000 )) ms"
  echo "== $suite"
  "$G2A" eval score --cases "$dir/cases.jsonl"
  if [ "${EVAL_JSON:-0}" = 1 ]; then
    "$G2A" eval score --cases "$dir/cases.jsonl" --json > "$dir/score.json"
  fi
done
