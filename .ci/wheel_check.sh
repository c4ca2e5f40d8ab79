#!/usr/bin/env bash
# What a user gets from `pip install .`: build the wheel, install it into a fresh venv outside the checkout, and run
# every `monopick` subcommand's --help and a 2-env demo from there (a module missing from the wheel fails here,
# where an editable install would still find it in the checkout).
set -euo pipefail
root="$(cd "$(dirname "$0")/.." && pwd)"
work="$(mktemp -d)"
trap 'rm -rf "$work"' EXIT
cp -r "$root/monopick" "$root/kernels" "$root/scenes" "$root/pyproject.toml" "$root/setup.py" "$root/README.md" "$work/"
find "$work" -name __pycache__ -prune -exec rm -rf {} + -o -name '*.egg-info' -prune -exec rm -rf {} +
python3 -m pip wheel -q --no-deps -w "$work/dist" "$work" 2>&1 | grep -v "^WARNING: Location" || true
python3 -m venv "$work/venv"
"$work/venv/bin/python" -m pip install -q --upgrade pip 2>&1 | grep -v "^WARNING: Location" || true
"$work/venv/bin/python" -m pip install -q "torch==2.13.0" "$work"/dist/monopick-*.whl 2>&1 | grep -v "^WARNING: Location" || true
cd "$work"  # outside the checkout: only the installed package can be imported
for command in train grad-demo demo eval export-usd export-onnx compare; do
  "$work/venv/bin/monopick" "$command" --help > /dev/null || { echo "wheel check: monopick $command --help failed"; exit 1; }
done
"$work/venv/bin/monopick" demo --policy expert --num-envs 2 --device cpu --image-size 16 --out "$work/demo" --quiet \
  || { echo "wheel check: the 2-env demo failed from the installed wheel"; exit 1; }
echo "wheel check: every subcommand's --help and a 2-env demo ran from the installed wheel"
