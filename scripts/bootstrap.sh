#!/usr/bin/env bash
# Idempotent setup used by `make studio` and `make test`: a .venv in the repo, torch 2.13.0
# (CPU build) before everything else, the package with all extras, and the Debian packages the
# tests need. A second run with nothing to do takes seconds.
set -euo pipefail
cd "$(dirname "$0")/.."

PYTHON=${PYTHON:-python3.11}
command -v "$PYTHON" >/dev/null 2>&1 || PYTHON=python3
VENV=.venv
STAMP=$VENV/.ogvla-installed

if [ ! -x "$VENV/bin/python" ]; then
  echo "bootstrap: creating $VENV with $($PYTHON --version)"
  "$PYTHON" -m venv "$VENV"
  "$VENV/bin/pip" install -q --upgrade pip
fi

# torch first and pinned: an unpinned torch (or one pulled in by diffusers) is a multi-GB CUDA build.
# For a CUDA build on a GPU box, install it yourself first, e.g.
#   .venv/bin/pip install torch==2.13.0 --index-url https://download.pytorch.org/whl/cu128
# then run make: the check below sees a working torch and keeps it.
if ! "$VENV/bin/python" -c "import torch" >/dev/null 2>&1; then
  echo "bootstrap: installing torch==2.13.0"
  "$VENV/bin/pip" install -q "torch==2.13.0"
fi

if [ ! -f "$STAMP" ] || [ pyproject.toml -nt "$STAMP" ]; then
  echo "bootstrap: installing ogvla-studio with extras [sim,dev]"
  "$VENV/bin/pip" install -q -e ".[sim,dev]"
  touch "$STAMP"
fi

need=()
[ -x /usr/bin/chromium ] || need+=(chromium)
dpkg -s libosmesa6 >/dev/null 2>&1 || need+=(libosmesa6)
if [ ${#need[@]} -gt 0 ]; then
  if [ "$(id -u)" = 0 ] && command -v apt-get >/dev/null 2>&1; then
    echo "bootstrap: apt-get install ${need[*]}"
    apt-get update -q >/dev/null
    DEBIAN_FRONTEND=noninteractive apt-get install -y -q "${need[@]}" >/dev/null
  else
    echo "bootstrap: missing Debian packages: ${need[*]}" >&2
    echo "           install them with: sudo apt-get install ${need[*]}" >&2
    echo "           (browser tests and simulator tests are skipped without them)" >&2
  fi
fi
