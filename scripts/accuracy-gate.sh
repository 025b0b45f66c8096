#!/usr/bin/env bash
# The grounding accuracy gate of .ci/run: a fixed subset of the evaluation suites (real photos
# first) grounded with the shipped configs, each scored against a floor. The floors are what
# the current code reaches on exactly these cases minus a stated margin (see GATES below and
# configs/eval/README.md), so a change that makes grounding worse fails CI.
#
#   ./scripts/accuracy-gate.sh [OUT_DIR]     (default $XDG_CACHE_HOME/gaze2act/gate)
#
# Cases are deterministic (fixed seeds) and regenerated only when missing or made otherwise.
set -euo pipefail
source "$(dirname "${BASH_SOURCE[0]}")/env.sh"
cd "$GAZE2ACT_ROOT"

OUT="${1:-${XDG_CACHE_HOME:-$HOME/.cache}/gaze2act/gate}"
G2A="$GAZE2ACT_ROOT/bin/gaze2act"
[ -x "$G2A" ] || { echo "$G2A missing: run ./scripts/setup.sh" >&2; exit 1; }
log() { printf '\033[1m[gate]\033[0m %s\n' "$*" >&2; }

photos=()
for frames in "$GAZE2ACT_ROOT/../shared/fixtures/aria/frames" "$GAZE2ACT_DEPS/shared/fixtures/aria/frames"; do
  if compgen -G "$frames/*.png" > /dev/null; then photos=("$frames"/*.png); break; fi
done
photos+=("$GAZE2ACT_DEPS/fixtures/middlebury/motorcycle_left.png")

# name | how the cases are made | grounding config | bounds (eval score --min/--max)
GATES=(
  "homography|--homography ${photos[*]} --rotations 0,90,180 --pairs-per-image 1 --points 4 --seed 7|configs/perception-xfeat.yml|--min within_5px=@HOMOGRAPHY_MIN@"
  "stereo|--stereo $GAZE2ACT_DEPS/fixtures/middlebury --points 30 --seed 7|configs/perception-xfeat.yml|--min within_5px=@STEREO_MIN@"
  "object-level|--suite configs/eval/object-level.yml --limit 27|configs/perception.yml|--min intent=@OBJECT_MIN@"
  "object-level+sim-sam|--suite configs/eval/object-level.yml --limit 27|configs/perception-sim-sam.yml|--min intent=@SIMSAM_OBJECT_MIN@"
)
# A gate named `CASES+variant` grounds the cases of gate `CASES` with another config.
# Floors: what this code measured on exactly these cases (2-core CPU; configs/eval/README.md,
# "The accuracy gate"), minus a margin of about 3 cases per gate.
HOMOGRAPHY_MIN=0.91   # measured 36/36 = 1.000 of points within 5 px (xfeat)
STEREO_MIN=0.73       # measured 25/30 = 0.833 within 5 px (xfeat)
OBJECT_MIN=0.62       # measured 20/27 = 0.741 intent (weight-free default)
SIMSAM_OBJECT_MIN=0.73  # measured 23/27 = 0.852 intent (the learned segmenter, the simulated dataflows' default; table-plane context)

# Bumped when `eval cases` writes fields older cases lack (2: each view's camera geometry).
CASES_FORMAT=2

failed=0
for gate in "${GATES[@]}"; do
  IFS='|' read -r name make config bounds <<< "$gate"
  bounds="${bounds//@HOMOGRAPHY_MIN@/$HOMOGRAPHY_MIN}"
  bounds="${bounds//@STEREO_MIN@/$STEREO_MIN}"
  bounds="${bounds//@OBJECT_MIN@/$OBJECT_MIN}"
  bounds="${bounds//@SIMSAM_OBJECT_MIN@/$SIMSAM_OBJECT_MIN}"
  dir="$OUT/${name%%+*}"
  # The cases are remade when missing or made by other arguments or an older case format
  # (`made-by` records both).
  stamp="$CASES_FORMAT $make"
  if [ ! -s "$dir/cases.jsonl" ] || [ "$(cat "$dir/made-by" 2>/dev/null)" != "$stamp" ]; then
    rm -rf "$dir"
    log "$name: generating cases"
    # shellcheck disable=SC2086  # `make` is a word list by design
    "$G2A" eval cases $make --out "$dir" > /dev/null
    printf '%s' "$stamp" > "$dir/made-by"
  fi
  rm -rf "$dir/pred"
  mkdir -p "$dir/pred"
  log "$name: ground --batch --config $config"
  "$G2A" ground --batch "$dir/cases.jsonl" --config "$config" > /dev/null || log "$name: ground exited non-zero"
  # shellcheck disable=SC2086
  if ! "$G2A" eval score --cases "$dir/cases.jsonl" $bounds; then
    failed=1
  fi
done

# Tracking: the 10 s episode of the hand reaching cup A (eval track's default scene), the
# learned segmenter reshaping the mask each frame. Measured median IoU 0.988; the mask prompt
# that compounded its own answers (before track_prior_logit) reached 0.756.
TRACK_MIN=0.85
log "track: eval track --config configs/perception-sim-sam.yml --min-median $TRACK_MIN"
if ! "$G2A" eval track --config configs/perception-sim-sam.yml --min-median "$TRACK_MIN"; then
  failed=1
fi

[ "$failed" = 0 ] || { echo "accuracy gate failed" >&2; exit 1; }
log "all gates met"
