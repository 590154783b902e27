#!/usr/bin/env bash
# Creates bench/lammps/.venv with the LAMMPS wheel (BROWNIAN, EXTRA-PAIR, MOLECULE, OPENMP) and the
# MPICH wheel, then prints the lmp binary. Idempotent: reuses the venv and skips pip when both
# packages are already at the pinned versions.
set -euo pipefail
here="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
venv="$here/.venv"
py="${PYTHON:-python3.11}"
command -v "$py" >/dev/null 2>&1 || py=python3
[ -x "$venv/bin/python" ] || "$py" -m venv "$venv"
if ! "$venv/bin/python" -c 'import importlib.metadata as m; assert m.version("lammps")=="2025.7.22.4.0"; m.version("mpich")' 2>/dev/null; then
  "$venv/bin/python" -m pip install --quiet --upgrade pip
  "$venv/bin/python" -m pip install --quiet "lammps==2025.7.22.4.0" mpich
fi
lmp="$("$venv/bin/python" -c 'import lammps, os; print(os.path.join(os.path.dirname(lammps.__file__), "lmp"))')"
[ -x "$lmp" ] || lmp="$(find "$venv" -type f -name lmp -perm -u+x | head -1)"
echo "lmp: $lmp"
echo "mpirun: $(ls "$venv/bin/mpirun" 2>/dev/null || echo 'not found')"
echo "export LD_LIBRARY_PATH=$venv/lib:\${LD_LIBRARY_PATH:-}"
