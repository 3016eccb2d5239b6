#!/usr/bin/env bash
# Run the whole test suite: serial pytest, then the MPI tests under mpirun -n 2.
set -euo pipefail
cd "$(dirname "$0")/.."
export OMPI_ALLOW_RUN_AS_ROOT=1 OMPI_ALLOW_RUN_AS_ROOT_CONFIRM=1
# Numba's on-disk cache does not track calls into other modules (a kernel that inlines
# shapes.signed_distance keeps the old machine code when only shapes.py changes): key the cache
# folder on the source tree so an edit never runs stale compiled code.
src_hash=$(cat $(find hcg_fe2 -name '*.py' | sort) | sha1sum | cut -c1-12)
export NUMBA_CACHE_DIR="${NUMBA_CACHE_DIR:-$PWD/.cache/numba-$src_hash}" XDG_CACHE_HOME="${XDG_CACHE_HOME:-$PWD/.cache}"
export MPLBACKEND=Agg
PY=.venv/bin/python
# The serial tests on both cores: the HCG calibration tests (about a third of the serial time,
# pure RVE work) in a second pytest process next to all the others; one BLAS thread each, so the
# two do not oversubscribe the cores. Both must pass; the second one's output follows the first's.
export OPENBLAS_NUM_THREADS="${OPENBLAS_NUM_THREADS:-1}" OMP_NUM_THREADS="${OMP_NUM_THREADS:-1}"
mkdir -p .cache
side_log=.cache/test_cg_calibration.log
$PY -m pytest -q tests/test_cg_calibration.py "$@" > "$side_log" 2>&1 &
side=$!
main_rc=0
$PY -m pytest -q tests --ignore=tests/test_cg_calibration.py "$@" || main_rc=$?
side_rc=0
wait $side || side_rc=$?
echo "--- tests/test_cg_calibration.py (run alongside) ---"
cat "$side_log"
if [ $main_rc -ne 0 ] || [ $side_rc -ne 0 ]; then
  exit 1
fi
if ls tests/test_*mpi*.py >/dev/null 2>&1; then
  mpirun --allow-run-as-root --oversubscribe -n 2 -x OPENBLAS_NUM_THREADS=1 -x OMP_NUM_THREADS=1 $PY -m mpi4py -m pytest -q --color=no -m mpi tests
fi
