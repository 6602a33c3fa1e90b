#!/usr/bin/env bash
# The whole test suite (lint + pytest), on CPU. Extra arguments go to pytest.
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")"
bash scripts/bootstrap.sh
.venv/bin/ruff check spartn tests
# The test files run in parallel, one file per worker at a time (a file's module fixtures are built once):
# SPARTN_TEST_WORKERS workers (default: the cores, at most 4; 0 runs everything in this process).
cores="$(nproc)"
workers="${SPARTN_TEST_WORKERS:-$(( cores < 4 ? cores : 4 ))}"
exec .venv/bin/python -m pytest -n "$workers" --dist loadfile "$@"
