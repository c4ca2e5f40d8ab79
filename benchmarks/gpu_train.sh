#!/bin/sh
# Train side by side on one GPU for MINUTES, across device calls, then (EVAL=1) the 150-episode table of every run.
# MINUTES counts each run's set-up and kernel compilation too (about 4 min for three runs at once on a fresh
# machine, seconds once Warp's kernel cache is warm): keep MINUTES + 1 under the call's limit.
# Run after the wheels are staged (see README). RUNS lists NAME=PRESET[,EXTRA,ARGS,...]; checkpoints stay in
# runs/gpu/NAME on the device's disk, which a warm device keeps between calls, so RESUME=1 in the next call continues
# every run exactly. Only 8 files come back from a device call: every run's metrics.csv, policy.pt, plots and log,
# and the evaluation, come back as one archive, $OUT/runs.tar.gz (or ./gpu_out); it is written once training ends
# and again after the evaluation, so a call cut short during the evaluation still returns the policies.
# INIT=NAME=FILE[,NAME=FILE] starts a new run from a policy file's weights (`monopick train --init-policy`);
# NAME=partial:FILE loads only what the run's network shares with the file's (`--init-partial`).
# PERTURB="dim mount ..." adds a Table 1 row per held-out image perturbation to the evaluation (`--perturb`).
# Usage on the device machine:
#   MINUTES=7 RUNS="pixels=paper-pixels state=paper-state" sh benchmarks/gpu_train.sh
#   MINUTES=7 RESUME=1 EVAL=1 RUNS="..." sh benchmarks/gpu_train.sh      # the next call
OUT=${OUT:-gpu_out}
MINUTES=${MINUTES:-4}
RUNS=${RUNS:-paper-pixels=paper-pixels paper-state=paper-state}
KEEP=runs/gpu
LOGS=$KEEP/logs
mkdir -p "$OUT" "$LOGS"
export PYTHONPATH=${PYTHONPATH:-/tmp/site} PYTHONUNBUFFERED=1
python3 -m pip install -q --no-deps --no-build-isolation -e . > "$LOGS/pip.log" 2>&1 || { cat "$LOGS/pip.log"; exit 1; }
nvidia-smi --query-gpu=name,driver_version --format=csv,noheader
git log --oneline -1 2>/dev/null
resume=""
[ "${RESUME:-0}" = 1 ] && resume="--resume"
names=""
for run in $RUNS; do names="$names ${run%%=*}"; done
pack() {
  # shellcheck disable=SC2086
  (cd "$KEEP" && tar czf - --exclude=checkpoint.pt --exclude='*.tmp' --exclude=tb logs eval $names 2>/dev/null) \
    > "$OUT/runs.tar.gz"
}
date +%T
for run in $RUNS; do
  name=${run%%=*}
  init=""
  for pair in $(echo "${INIT:-}" | tr ',' ' '); do
    [ "${pair%%=*}" = "$name" ] || continue
    case ${pair#*=} in
      partial:*) init="--init-policy ${pair#*=partial:} --init-partial" ;;
      *) init="--init-policy ${pair#*=}" ;;
    esac
  done
  # shellcheck disable=SC2046,SC2086
  python3 -m monopick.train --preset $(echo "${run#*=}" | tr ',' ' ') --max-minutes "$MINUTES" \
    --checkpoint-every 100000 --out "$KEEP/$name" $resume $init --quiet >> "$LOGS/$name.log" 2>&1 &
done
wait
date +%T
policies="--policy expert"
for name in $names; do
  echo "$name: $(tail -n 1 "$LOGS/$name.log")"
  policies="$policies --policy $KEEP/$name/policy.pt"
done
pack
if [ "${EVAL:-0}" = 1 ]; then
  # shellcheck disable=SC2086
  perturb=""
  for name in ${PERTURB:-}; do perturb="$perturb --perturb $name"; done
  python3 -m monopick.cli eval $policies --episodes 150 --image-size 64 --device cuda --record-failures 0 \
    $perturb --out "$KEEP/eval" --quiet 2>&1 | grep -v "^Module\|^Warp\|^ "
  pack
  date +%T
fi
