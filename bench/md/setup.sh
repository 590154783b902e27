#!/usr/bin/env bash
# Installs the MD peers for bench/md/peers.py: a venv at bench/md/.venv with OpenMM 8.6.1 (CPU
# platform) and NumPy from PyPI, and Debian's GROMACS (gmx, gmx_d). Idempotent.
set -euo pipefail
here="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
venv="$here/.venv"
py="${PYTHON:-python3.11}"
command -v "$py" >/dev/null 2>&1 || py=python3
[ -x "$venv/bin/python" ] || "$py" -m venv "$venv"
if ! "$venv/bin/python" -c 'import importlib.metadata as m; assert m.version("openmm")=="8.6.1"; m.version("numpy")' 2>/dev/null; then
  "$venv/bin/python" -m pip install --quiet --upgrade pip
  "$venv/bin/python" -m pip install --quiet "openmm==8.6.1" numpy
fi
if ! command -v gmx >/dev/null 2>&1; then
  sudo_cmd=""
  [ "$(id -u)" -eq 0 ] || sudo_cmd="sudo"
  $sudo_cmd apt-get update -qq
  DEBIAN_FRONTEND=noninteractive $sudo_cmd apt-get install -y -qq gromacs >/dev/null
fi
echo "python: $venv/bin/python"
echo "gmx: $(command -v gmx)"
