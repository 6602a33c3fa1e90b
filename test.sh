#!/usr/bin/env bash
# The whole test suite (lint + pytest), on CPU. Extra arguments go to pytest.
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")"
bash scripts/bootstrap.sh
.venv/bin/ruff check spartn tests
exec .venv/bin/python -m pytest "$@"
