#!/bin/sh
# Train the shipped policies in one device call (after the wheels are staged; see DEVELOPERS.md): the pixel policy
# and the state baseline side by side on one GPU for MINUTES each, then the 150-episode table of both and the expert.
# Usage on the device machine: MINUTES=4 sh benchmarks/gpu_train.sh   (writes under $OUT, or ./gpu_out)
OUT=${OUT:-gpu_out}
MINUTES=${MINUTES:-4}
mkdir -p "$OUT"
export PYTHONPATH=${PYTHONPATH:-/tmp/site} PYTHONUNBUFFERED=1
python3 -m pip install -q --no-deps --no-build-isolation -e . > "$OUT/pip.log" 2>&1 || { cat "$OUT/pip.log"; exit 1; }
nvidia-smi --query-gpu=name,driver_version --format=csv,noheader
git log --oneline -1 2>/dev/null
date +%T
python3 -m monopick.train --preset paper-pixels --max-minutes "$MINUTES" --checkpoint-every 100000 --out "$OUT/pixels" --quiet > "$OUT/pixels.log" 2>&1 &
python3 -m monopick.train --preset paper-state --max-minutes "$MINUTES" --checkpoint-every 100000 --out "$OUT/state" --quiet > "$OUT/state.log" 2>&1 &
wait
date +%T
tail -n 2 "$OUT/pixels.log" "$OUT/state.log"
python3 -m monopick.cli eval --policy expert --policy "$OUT/state/policy.pt" --policy "$OUT/pixels/policy.pt" \
  --episodes 150 --image-size 64 --device cuda --out "$OUT/eval" --quiet 2>&1 | grep -v "^Module\|^Warp\|^ "
date +%T
rm -rf "$OUT"/*/checkpoint.pt "$OUT"/*/tb  # too large to bring back; policy.pt, metrics.csv and the plots come back
