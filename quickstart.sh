#!/usr/bin/env bash
# The main job: the `quick` experiment on the bundled benchmark (collect → NeRFs → augment → BC → eval → report).
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")"
bash scripts/bootstrap.sh
exec .venv/bin/spartn experiment quick --out "${1:-runs/quick}" "${@:2}"
