# The two commands of the README: `make demo` and `make test`.
.PHONY: setup demo test bench
setup:
	bash scripts/setup.sh
demo: setup
	.venv/bin/python demos/demo_geometry.py --outdir results/demo_geometry
	OMPI_ALLOW_RUN_AS_ROOT=1 OMPI_ALLOW_RUN_AS_ROOT_CONFIRM=1 mpirun --allow-run-as-root --oversubscribe -n 2 \
	  .venv/bin/python -m mpi4py demos/demo_fe2_prism.py --outdir results/demo_fe2
test: setup
	bash scripts/test.sh
bench: setup
	.venv/bin/python benchmarks/bench_geometry.py
	.venv/bin/python benchmarks/bench_discrete.py
	.venv/bin/python benchmarks/bench_rve.py
	.venv/bin/python benchmarks/bench_rve_large.py --mix C30 --box 250 --increments 12 --max-strain 1.8e-4
	.venv/bin/python benchmarks/bench_rve_memory.py
	.venv/bin/python benchmarks/bench_reinforcement.py
	mpirun --allow-run-as-root --oversubscribe -n 2 .venv/bin/python -m mpi4py benchmarks/bench_fe2.py
