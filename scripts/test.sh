#!/usr/bin/env bash
# Run the whole test suite: serial pytest, then the MPI tests under mpirun -n 2.
set -euo pipefail
cd "$(dirname "$0")/.."
export OMPI_ALLOW_RUN_AS_ROOT=1 OMPI_ALLOW_RUN_AS_ROOT_CONFIRM=1
export NUMBA_CACHE_DIR="${NUMBA_CACHE_DIR:-$PWD/.cache/numba}" XDG_CACHE_HOME="${XDG_CACHE_HOME:-$PWD/.cache}"
export MPLBACKEND=Agg
PY=.venv/bin/python
$PY -m pytest -q -m "not mpi" tests "$@"
if ls tests/test_*mpi*.py >/dev/null 2>&1; then
  mpirun --allow-run-as-root --oversubscribe -n 2 $PY -m mpi4py -m pytest -q -m mpi tests
fi
