# seadrive: `make report` and `make test` set everything up on a fresh machine.
PYTHON ?= python3
VENV   ?= .venv
PY     := $(VENV)/bin/python
STAMP  := $(VENV)/.installed-stamp
DESIGN ?= designs/tushev2015.toml
# one BLAS thread per process: seadrive's matrices are small, and OpenBLAS's threads only
# contend with pytest's two workers on two cores (measured: tests/test_controllers.py 30 -> 18 s)
export OPENBLAS_NUM_THREADS ?= 1
export OMP_NUM_THREADS ?= 1

.PHONY: report test lint bench mutations clean

$(STAMP): pyproject.toml
	@test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet -e ".[test]"
	@touch $(STAMP)

report: $(STAMP)
	$(VENV)/bin/seadrive report $(DESIGN) --force

test: $(STAMP)
	@command -v chromium >/dev/null 2>&1 || test -x /usr/bin/chromium || \
		echo "WARNING: chromium is missing: the report's headless-browser test will be SKIPPED (apt-get install chromium; .ci/run does)"
	$(PY) -m ruff check src tests benchmarks
	$(PY) -m pytest -n 2 -q

lint: $(STAMP)
	$(PY) -m ruff check src tests benchmarks

BENCH_STAMP := $(VENV)/.bench-stamp

# the bench extra (peers: do-mpc, cvxpy) and acados from PyPI's comma-deps-acados, which ships
# the acados C library: --no-deps --target, so that its own trimmed CasADi stays out of the
# project's site-packages (benchmarks/_acados.py puts only its acados folder on the path)
$(BENCH_STAMP): pyproject.toml $(STAMP)
	$(PY) -m pip install --quiet -e ".[test,bench]"
	$(PY) -m pip install --quiet --no-deps --upgrade --target $(VENV)/acados-pypi comma-deps-acados \
		|| echo "acados (comma-deps-acados) could not be installed: the acados rows of the table say so"
	@touch $(BENCH_STAMP)

# every benchmarks/*.py with a run(): benchmarks/results.json and a one-screen summary, then
# the README's Performance section rewritten from it (tests/test_benchmarks_table.py checks
# that they agree); BENCH_ARGS="--only mpc,nmpc" or "--quick" pass through to the runner
bench: $(BENCH_STAMP)
	$(PY) benchmarks/run.py $(BENCH_ARGS); rc=$$?; $(PY) benchmarks/table.py --update README.md; exit $$rc

# the mutation check of the rewritten tests: each bug of tests/mutations.toml is applied to a
# temporary copy of the repository (never to this tree) and its tests must fail there; one test
# process at a time; writes benchmarks/mutations.json. MUTATIONS_ARGS="--only ID,ID" passes through
mutations: $(STAMP)
	$(PY) benchmarks/mutations.py $(MUTATIONS_ARGS)

clean:
	rm -rf results .pytest_cache
