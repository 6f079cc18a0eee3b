# The two commands of the README: `make demo` (set up + run the main job) and `make test`.
.PHONY: setup demo test lint bench clean

setup:
	bash scripts/setup.sh

demo: setup
	bash scripts/demo.sh

lint: setup
	.venv/bin/ruff check src tests benchmarks scripts

test: setup lint
	OMP_NUM_THREADS=1 .venv/bin/python -m pytest -n 2 --dist loadgroup -q

bench: setup
	.venv/bin/python benchmarks/io_bench.py

clean:
	rm -rf demo_out .pytest_cache .ruff_cache
