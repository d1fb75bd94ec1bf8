#!/usr/bin/env bash
# Create ./.venv when it is missing and install wm-bo into it (editable).
#   scripts/bootstrap.sh          runtime dependencies
#   scripts/bootstrap.sh --dev    plus the test and lint tools and the dask extra (its tests
#                                 run a real cluster)
# torch is pinned to 2.13.0 and installed first: that release has a CPU build on PyPI's local
# mirror here, while an open-ended requirement would pull a multi-GB CUDA build.
set -euo pipefail
cd "$(dirname "$0")/.."
extras=""
[ "${1:-}" = "--dev" ] && extras="[dev,dask]"
if [ ! -x .venv/bin/python ]; then
  python3 -m venv .venv
  .venv/bin/python -m pip install -q --upgrade pip
fi
if ! .venv/bin/python -c "import torch" 2>/dev/null; then
  .venv/bin/python -m pip install -q "torch==2.13.0"
fi
stamp=".venv/.wm-bo-installed${extras}"
if [ ! -f "$stamp" ] || [ pyproject.toml -nt "$stamp" ]; then
  .venv/bin/python -m pip install -q -e ".${extras}"
  touch "$stamp"
fi
