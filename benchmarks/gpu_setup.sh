# Sourced by the gpu_*.sh scripts (with OUT set to their output folder and RETURN to what comes back): installs
# the project over the staged wheels, names the card and the commit, and defines `quiet`, a filter that drops
# Warp's start-up and module-load lines and appends the rest to $OUT/all.log.
mkdir -p "$OUT" "$RETURN"
export PYTHONPATH=${PYTHONPATH:-/tmp/site} PYTHONUNBUFFERED=1
python3 -m pip install -q --no-deps --no-build-isolation -e . > "$OUT/pip.log" 2>&1 || { cat "$OUT/pip.log"; exit 1; }
nvidia-smi --query-gpu=name,driver_version --format=csv,noheader
git log --oneline -1 2>/dev/null
quiet() { grep -v "^Module\|^Warp\|CUDA Toolkit\|Devices:\|\"cpu\"\|\"cuda:0\"\|Kernel cache\|/root/.cache" | tee -a "$OUT/all.log"; }
