#!/bin/sh
# Train the shipped policies in one device call (after the wheels are staged; see DEVELOPERS.md): each preset of
# PRESETS side by side on one GPU for MINUTES, then the 150-episode table of every policy trained.
# Usage on the device machine: MINUTES=4 PRESETS="paper-pixels paper-state" sh benchmarks/gpu_train.sh
# (writes under $OUT, or ./gpu_out)
OUT=${OUT:-gpu_out}
MINUTES=${MINUTES:-4}
PRESETS=${PRESETS:-paper-pixels paper-state}
mkdir -p "$OUT"
export PYTHONPATH=${PYTHONPATH:-/tmp/site} PYTHONUNBUFFERED=1
python3 -m pip install -q --no-deps --no-build-isolation -e . > "$OUT/pip.log" 2>&1 || { cat "$OUT/pip.log"; exit 1; }
nvidia-smi --query-gpu=name,driver_version --format=csv,noheader
git log --oneline -1 2>/dev/null
date +%T
policies=""
for preset in $PRESETS; do
  python3 -m monopick.train --preset "$preset" --max-minutes "$MINUTES" --checkpoint-every 100000 \
    --out "$OUT/$preset" --quiet > "$OUT/$preset.log" 2>&1 &
  policies="$policies --policy $OUT/$preset/policy.pt"
done
wait
date +%T
for preset in $PRESETS; do tail -n 1 "$OUT/$preset.log"; done
# shellcheck disable=SC2086
python3 -m monopick.cli eval $policies --episodes 150 --image-size 64 --device cuda --out "$OUT/eval" --quiet 2>&1 \
  | grep -v "^Module\|^Warp\|^ "
date +%T
rm -rf "$OUT"/*/checkpoint.pt "$OUT"/*/tb  # too large to bring back; policy.pt, metrics.csv and the plots come back
