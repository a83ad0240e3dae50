#!/usr/bin/env bash
# Copy the summary files of an `eil run` or `eil eval` folder (no data, no weights) to a
# folder under docs/measured/, from which `eil results` regenerates docs/results.md.
# usage: scripts/keep-run.sh RUN_OR_EVAL_FOLDER docs/measured/NAME
set -euo pipefail
src=${1:?usage: scripts/keep-run.sh RUN_OR_EVAL_FOLDER docs/measured/NAME}
dst=${2:?usage: scripts/keep-run.sh RUN_OR_EVAL_FOLDER docs/measured/NAME}
[ -f "$src/.eil-run" ] || { echo "$src: not an eil run or eval folder (no .eil-run)" >&2; exit 2; }
[ -e "$dst" ] && { echo "$dst exists: remove it first" >&2; exit 2; }
dst=$(realpath -m "$dst")
mkdir -p "$dst"
cd "$src"
find . \( -name .eil-run -o -name pipeline.json -o -name results.json -o -name results.md \
    -o -name report.json -o -name alignment.png -o -name table.md -o -name 'returns*.png' \
    -o -name reward.png \
    -o \( -name config.json -path './config.json' \) \
    -o \( -name metrics.json -path './embed*/metrics.json' \) \) -type f -print0 |
    while IFS= read -r -d '' f; do mkdir -p "$dst/$(dirname "$f")" && cp "$f" "$dst/$f"; done
echo "kept $(find "$dst" -type f | wc -l) files in $dst"
