#!/usr/bin/env bash
# Install what is missing on a Debian 12 machine (apt + .venv), idempotently.
set -euo pipefail
cd "$(dirname "$0")/.."
APT_PACKAGES="python3-dolfinx python3-gmsh python3-numba python3-scipy python3-numpy python3-h5py \
python3-pytest python3-matplotlib python3-mpi4py python3-petsc4py python3-venv \
libopenblas0-pthread openmpi-bin"
missing=""
for p in $APT_PACKAGES; do
  dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing="$missing $p"
done
if [ -n "$missing" ]; then
  echo "[setup] installing:$missing"
  SUDO=""; [ "$(id -u)" = 0 ] || SUDO=sudo
  $SUDO apt-get update -qq
  DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq $missing
else
  echo "[setup] system packages present"
fi
if [ ! -x .venv/bin/python ]; then
  echo "[setup] creating .venv (system site packages)"
  /usr/bin/python3 -m venv --system-site-packages .venv
fi
if ! .venv/bin/python -c "import sys, hcg_fe2; sys.exit(getattr(hcg_fe2, '__file__', None) is None)" 2>/dev/null || [ pyproject.toml -nt .venv/.hcg_fe2_installed ]; then
  echo "[setup] pip install -e . (no dependency resolution: Debian provides numpy/scipy/numba/h5py)"
  .venv/bin/pip install --quiet --no-build-isolation --no-deps -e .
  touch .venv/.hcg_fe2_installed
fi
.venv/bin/python -c "import numpy, scipy, numba, h5py, gmsh, dolfinx; print('[setup] ok: numpy', numpy.__version__, 'numba', numba.__version__, 'dolfinx', dolfinx.__version__)"
