#!/bin/sh
# The GPU figures the open issues ask for, in one device call (after the wheels are staged: benchmarks/gpu_repack.sh says how).
# Usage on the device machine: sh benchmarks/gpu_checklist.sh
# Only 8 files come back from a device call: the outputs are written to runs/gpu_checklist and come back as
# $OUT/checklist.tar.gz (or ./gpu_out), with all.log beside it.
RETURN=${OUT:-gpu_out}
OUT=runs/gpu_checklist
. benchmarks/gpu_setup.sh
date +%T; timeout 200 python3 -m monopick.cli demo --policy expert --num-envs 256 --device cuda --json --quiet --out "$OUT/demo256" 2>&1 | quiet
date +%T; timeout 90 python3 -m monopick.cli eval --policy expert --episodes 150 --device cuda --out "$OUT/eval" --quiet 2>&1 | quiet
date +%T; timeout 45 python3 -m benchmarks.step_profile --device cuda --num-envs 4096 --steps 10 2>&1 | quiet | tail -11
date +%T; timeout 150 python3 -m benchmarks --gpu --only env_step physics render --num-envs 1024 4096 16384 --sizes 64 128 --out "$OUT/bench" 2>&1 | quiet | tail -40
date +%T; timeout 80 python3 -m benchmarks.train_step --device cuda --num-envs 4096 --modes pixels state --networks paper fast 2>&1 | quiet | tail -6
date +%T; NCCL_NVLS_ENABLE=0 timeout 40 python3 -m torch.distributed.run --standalone --nproc-per-node 1 -m monopick.train --preset gpu-state \
  --iterations 5 --out "$OUT/torchrun1" --quiet 2>&1 | quiet | tail -3
date +%T; timeout 60 python3 -m pytest -q -o addopts="" -p no:cacheprovider tests/test_env.py -k stream 2>&1 | quiet | tail -3
date +%T
tar czf "$RETURN/checklist.tar.gz" -C "$OUT" . && cp "$OUT/all.log" "$RETURN/"
