# The two commands of the README: `make run` and `make test`. Both create .venv on first use and (re)install the
# project whenever pyproject.toml changes; nothing else is needed on a fresh machine with Python ≥ 3.11.
PYTHON ?= python3
VENV := .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.installed

.PHONY: run test unit lint bench fidelity clean

$(PY):
	$(PYTHON) -m venv $(VENV)

$(STAMP): pyproject.toml | $(PY)
	$(PY) -m pip install --quiet --disable-pip-version-check --upgrade pip
	$(PY) -m pip install --quiet --disable-pip-version-check -e '.[test,dev,ray,view,foxglove,qualisys,motioncapture]'
	touch $(STAMP)

run: $(STAMP)
	$(VENV)/bin/fleet run missions/two_drone_plank.yaml

# Two workers: the tests that start processes run in order on one (tests/conftest.py), the rest beside them.
# pytest exits 5 when it collected no tests: that is reported as a failure, never as a pass.
test: $(STAMP)
	@$(PY) -m pytest -q -n 2 --dist loadgroup $(PYTEST_ARGS); status=$$?; \
	if [ $$status -eq 5 ]; then echo "make test: pytest collected no tests" >&2; exit 1; fi; exit $$status

# The fast part: every test that starts no process (the `e2e` marker, tests/conftest.py).
unit: $(STAMP)
	@$(PY) -m pytest -q -n 2 -m "not e2e" $(PYTEST_ARGS)

lint: $(STAMP)
	$(VENV)/bin/ruff check .
	$(VENV)/bin/ruff format --check .
	@# The import contracts of docs/architecture.md §3 (pyproject.toml); the full report only when one is broken.
	@$(VENV)/bin/lint-imports --no-logo --no-cache > $(VENV)/lint-imports.txt 2>&1 \
		&& echo "lint-imports: every import contract kept" \
		|| { cat $(VENV)/lint-imports.txt; exit 1; }

bench: $(STAMP)
	$(PY) benchmarks/bench_dynamics.py
	$(PY) benchmarks/bench_firmware.py
	$(PY) benchmarks/bench_world.py
	$(PY) benchmarks/bench_fleet.py
	$(PY) benchmarks/bench_vekf.py
	$(PY) benchmarks/bench_qp.py
	$(PY) benchmarks/bench_vmpc.py
	$(PY) benchmarks/bench_groundstation.py
	$(PY) benchmarks/bench_payload_control.py
	$(PY) benchmarks/bench_planner.py
	$(PY) benchmarks/planner.py --trials 5 --counts 1,4,8,12
	$(PY) benchmarks/bench_floors.py

fidelity: $(STAMP)
	$(PY) benchmarks/fidelity.py

clean:
	rm -rf $(VENV) .pytest_cache .ruff_cache
