#!/bin/sh
# Re-split the staged wheel parts (.gpu/p0 .. .gpu/pN, written by ../shared/gpu/pack-wheels.sh) into parts of at most
# MIB MiB (default 40), so that one part fits beside the working tree in a device call's 64 MiB (the tree is ~10 MiB
# with the shipped policies). Usage on this machine: sh benchmarks/gpu_repack.sh [MIB]. Then, calls in quick
# succession: carry .gpu/pK and run `sh .gpu/pK/stage.sh` for K = 0 .. N; every later call starts with
# `export PYTHONPATH=/tmp/site` (benchmarks/gpu_setup.sh does it, and installs the project).
set -eu
mib=${1:-40}
[ -f .gpu/p0/stage.sh ] || { echo "no .gpu/p0/stage.sh: run bash ../shared/gpu/pack-wheels.sh first" >&2; exit 1; }
work=$(mktemp -d)
cp .gpu/p0/stage.sh "$work/stage.sh"
# in the order of the parts' own names (part.00, part.01, ...), wherever they lie (p10 sorts before p2)
find .gpu -name 'part.*' | awk -F/ '{print $NF, $0}' | sort | cut -d' ' -f2 | xargs cat > "$work/all.tar"
size=$(wc -c < "$work/all.tar")
split -b "${mib}m" -d "$work/all.tar" "$work/part."
rm "$work/all.tar"
n=$(ls "$work"/part.* | wc -l)
rm -rf .gpu/p*
i=0
for f in "$work"/part.*; do
  mkdir -p ".gpu/p$i" && mv "$f" ".gpu/p$i/$(basename "$f")" && echo "$n" > ".gpu/p$i/COUNT"
  cp "$work/stage.sh" ".gpu/p$i/stage.sh"
  i=$((i + 1))
done
rm -rf "$work"
echo "$size bytes in $n parts of <= $mib MiB: .gpu/p0 .. .gpu/p$((n - 1))"
