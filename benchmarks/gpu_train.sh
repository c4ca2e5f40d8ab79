#!/bin/sh
# Train side by side on one GPU for MINUTES, across device calls, then (EVAL=1) the 150-episode table of every run.
# Run after the wheels are staged (see DEVELOPERS.md). RUNS lists NAME=PRESET[,EXTRA,ARGS,...]; checkpoints stay in
# runs/gpu/NAME on the device's disk, which a warm device keeps between calls, so RESUME=1 in the next call continues
# every run exactly. metrics.csv, policy.pt, the plots and the logs come back under $OUT (or ./gpu_out).
# Usage on the device machine:
#   MINUTES=7 RUNS="pixels=paper-pixels state=paper-state" sh benchmarks/gpu_train.sh
#   MINUTES=7 RESUME=1 EVAL=1 RUNS="..." sh benchmarks/gpu_train.sh      # the next call
OUT=${OUT:-gpu_out}
MINUTES=${MINUTES:-4}
RUNS=${RUNS:-paper-pixels=paper-pixels paper-state=paper-state}
KEEP=runs/gpu
mkdir -p "$OUT" "$KEEP"
export PYTHONPATH=${PYTHONPATH:-/tmp/site} PYTHONUNBUFFERED=1
python3 -m pip install -q --no-deps --no-build-isolation -e . > "$OUT/pip.log" 2>&1 || { cat "$OUT/pip.log"; exit 1; }
nvidia-smi --query-gpu=name,driver_version --format=csv,noheader
git log --oneline -1 2>/dev/null
resume=""
[ "${RESUME:-0}" = 1 ] && resume="--resume"
date +%T
for run in $RUNS; do
  name=${run%%=*}
  # shellcheck disable=SC2046,SC2086
  python3 -m monopick.train --preset $(echo "${run#*=}" | tr ',' ' ') --max-minutes "$MINUTES" \
    --checkpoint-every 100000 --out "$KEEP/$name" $resume --quiet >> "$OUT/$name.log" 2>&1 &
done
wait
date +%T
policies="--policy expert"
for run in $RUNS; do
  name=${run%%=*}
  echo "$name: $(tail -n 1 "$OUT/$name.log")"
  mkdir -p "$OUT/$name"
  cp "$KEEP/$name"/metrics.csv "$KEEP/$name"/policy.pt "$KEEP/$name"/*.png "$OUT/$name/" 2>/dev/null
  policies="$policies --policy $KEEP/$name/policy.pt"
done
if [ "${EVAL:-0}" = 1 ]; then
  # shellcheck disable=SC2086
  python3 -m monopick.cli eval $policies --episodes 150 --image-size 64 --device cuda --out "$OUT/eval" --quiet 2>&1 \
    | grep -v "^Module\|^Warp\|^ "
  date +%T
fi
