#!/bin/sh
# The GPU figures of the differentiable kit (issue #24) in one device call, after the wheels are staged (README):
# gradient evaluations per second of the soft camera (64x64) and of a physics rollout at N = 1024 / 4096, and the
# three grad demos at N = 1024 (pose and sysid also at 4096). Outputs land in runs/gpu_grad and come back as
# $OUT/grad.tar.gz (or ./gpu_out), with all.log beside it.
# Usage on the device machine: sh benchmarks/gpu_grad.sh
RETURN=${OUT:-gpu_out}
OUT=runs/gpu_grad
. benchmarks/gpu_setup.sh
pack() { tar czf "$RETURN/grad.tar.gz" -C "$OUT" . && cp "$OUT/all.log" "$RETURN/"; }
date +%T; timeout 120 python3 -m benchmarks.grad_camera --device cuda --num-envs 16 1024 4096 --sizes 64 2>&1 | quiet | tail -6
date +%T; timeout 120 python3 -m benchmarks.grad_physics speed --device cuda --num-envs 16 1024 4096 --steps 300 2>&1 | quiet | tail -6
pack
for run in "sysid 1024" "pose 1024" "mount 1024" "sysid 4096" "pose 4096"; do
  set -- $run
  date +%T; timeout 150 python3 -m monopick.cli grad-demo "$1" --num-envs "$2" --device cuda --quiet --json \
    --out "$OUT/$1_$2" 2>&1 | quiet | tail -1
  pack
done
date +%T
