#!/usr/bin/env bash
# Training throughput of state PPO on this machine's CPU, a base commit against the working tree, one after the
# other in one run (issue #29's "before and after"): env steps per second of `monopick train` over MINUTES of wall
# clock, counting from the end of the first iteration (which compiles and loads the kernels).
# Usage: bash benchmarks/cpu_train_throughput.sh [BASE_COMMIT]   (MINUTES=2.5 by default; SKIP_1PROC=1 skips the
# one-process run)
set -euo pipefail
base=${1:-afe1da8}
minutes=${MINUTES:-2.5}
root="$(cd "$(dirname "$0")/.." && pwd)"
work="$(mktemp -d)"
trap 'git -C "$root" worktree remove --force "$work/base" >/dev/null 2>&1 || true; rm -rf "$work"' EXIT
git -C "$root" worktree add -q --detach "$work/base" "$base"
# The editable install maps monopick.kernels and monopick.scenes to this checkout's folders: give the base commit's
# own copies to its monopick package, so its code runs with its kernels.
ln -s ../kernels "$work/base/monopick/kernels"
ln -s ../scenes "$work/base/monopick/scenes"
rate() {  # env steps per second after the first iteration, from a run's metrics.csv
  python3 - "$1" <<'PY'
import csv, sys
rows = list(csv.DictReader(open(sys.argv[1])))
first, last = rows[0], rows[-1]
steps = float(last["env_steps"]) - float(first["env_steps"])
print(f"{steps / (float(last['wall_s']) - float(first['wall_s'])):.0f} env-steps/s over {len(rows) - 1} iterations")
PY
}
run() {  # NAME SOURCE_DIR ARGS...
  local name=$1 src=$2
  shift 2
  (cd "$src" && PYTHONPATH="$src" python3 -m monopick.train "$@" --max-minutes "$minutes" --out "$work/$name" \
    --quiet > "$work/$name.log" 2>&1) || { tail -5 "$work/$name.log"; exit 1; }
  echo "$name: $(rate "$work/$name/metrics.csv")"
}
echo "$(date -u +%F) $(nproc) cores, base $base against $(git -C "$root" rev-parse --short HEAD) + working tree"
run before "$work/base" --preset ppo-state --device cpu --num-envs 128
[ -n "${SKIP_1PROC:-}" ] || run after-1proc "$root" --preset ppo-state --device cpu --num-envs 128 --env policy_rate=60 \
  --env action_speed=1.8,1.8,1.8,9,9,9 --env episode_seconds=5
run after "$root" --preset ppo-state --device cpu --num-envs 128 --gpus 2 --env policy_rate=60 \
  --env action_speed=1.8,1.8,1.8,9,9,9 --env episode_seconds=5
# MuJoCo C (physics_backend='mujoco-c'), the same 60 Hz task, both cores: 128 envs per process, then the
# ppo-state-cpu preset's 512.
run after-c "$root" --preset ppo-state-cpu --num-envs 128 --gpus 2 --env policy_rate=60 \
  --env action_speed=1.8,1.8,1.8,9,9,9 --env episode_seconds=5
run after-c-512 "$root" --preset ppo-state-cpu --gpus 2 --env policy_rate=60 \
  --env action_speed=1.8,1.8,1.8,9,9,9 --env episode_seconds=5
