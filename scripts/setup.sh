#!/usr/bin/env bash
# Creates .venv/ in the repository root and installs coid (distribution coid-perception) and
# the networks' weights (coid-models, from models/) into it.
# The CPU build of torch is installed first (pinned), so that no CUDA build is pulled in;
# pyproject.toml itself declares ranges. Usage: scripts/setup.sh [EXTRAS], e.g. "nn,train,dev".
set -euo pipefail
cd "$(dirname "$0")/.."
extras="${1:-nn,train,plot}"
[ -x .venv/bin/python ] || python3 -m venv .venv
.venv/bin/python -m pip install -q --upgrade pip >/dev/null 2>&1 || true
if [[ ",$extras," == *",nn,"* || ",$extras," == *",train,"* ]]; then
  # Here a CPU wheel of this version lies on disk; elsewhere set COID_TORCH_ARGS, e.g. to
  # "--index-url <your CPU wheel index>", or install torch yourself first.
  .venv/bin/python -m pip install -q "torch==${COID_TORCH_VERSION:-2.13.0}" ${COID_TORCH_ARGS:-}
fi
if [[ ",$extras," == *",sim,"* ]] && ! ldconfig -p | grep -q libusb-1.0; then
  # Open3D's CPU build links Debian's libusb-1.0-0
  sudo_=""; [ "$(id -u)" = 0 ] || sudo_="sudo"
  $sudo_ apt-get update -qq && $sudo_ apt-get install -y -qq libusb-1.0-0 >/dev/null
fi
# the networks' weights (*.pt): their own distribution, coid-models, built from models/
.venv/bin/python -m pip install -q -e ./models
.venv/bin/python -m pip install -q -e ".[${extras}]"
