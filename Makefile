# The two commands of the README: `make demo` (set up + run the main job) and `make test`.
.PHONY: setup demo test lint bench clean

setup:
	bash scripts/setup.sh

demo: setup
	bash scripts/demo.sh

lint: setup
	.venv/bin/ruff check src tests benchmarks scripts

# the TVM tests run last, in a pytest process of their own (see tests/deploy/test_tvm.py)
# a test whose xdist worker dies natively ("node down: Not properly terminated", cause unknown, seen
# in several tests across stops) runs once more; an ordinary failure is never rerun
test: setup lint
	OMP_NUM_THREADS=1 .venv/bin/python -m pytest -n 2 -q -m "not tvm" --reruns 1 --only-rerun "crashed while running"
	OMP_NUM_THREADS=1 .venv/bin/python -m pytest -p no:xdist -q -m tvm

bench: setup
	.venv/bin/python benchmarks/io_bench.py

clean:
	rm -rf demo_out .pytest_cache .ruff_cache
