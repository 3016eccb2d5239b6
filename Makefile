# The two commands of the README: `make demo` and `make test`.
.PHONY: setup demo test bench
setup:
	bash scripts/setup.sh
demo: setup
	.venv/bin/python demos/demo_geometry.py --outdir results/demo_geometry
test: setup
	bash scripts/test.sh
bench: setup
	.venv/bin/python benchmarks/bench_geometry.py
