#!/bin/sh
# Issue #26's fault and fidelity figures in one device call, after the wheels are staged (README): the soak (4096
# worlds under random actions, the expert and the shipped pixel policy) and the speed-against-fidelity sweep
# (1024 worlds, 256 expert episodes per setting). Outputs land in runs/gpu_soak and come back as
# $OUT/soak.tar.gz (or ./gpu_out), with all.log beside it.
# Usage on the device machine: sh benchmarks/gpu_soak.sh
RETURN=${OUT:-gpu_out}
OUT=runs/gpu_soak
. benchmarks/gpu_setup.sh
pack() { tar czf "$RETURN/soak.tar.gz" -C "$OUT" . && cp "$OUT/all.log" "$RETURN/"; }
date +%T; timeout 260 python3 -m benchmarks.soak --device cuda --num-envs 4096 --minutes 1 \
  --policy random expert monopick/pretrained/paper-pixels.pt 2>&1 | quiet | tail -6
pack
date +%T; timeout 300 python3 -m benchmarks.fidelity --device cuda --num-envs 1024 --episodes 256 2>&1 | quiet | tail -14
pack
date +%T
