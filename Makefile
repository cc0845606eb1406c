# Two commands work on a fresh machine: `make run` and `make test`. Both create the virtual
# environment in .venv, install the bench (compiling the estimator's C core), then run.
PYTHON ?= python3
VENV := .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.installed
C_SOURCES := $(shell find estimator -name '*.c' -o -name '*.h' -o -name CMakeLists.txt 2>/dev/null)
RESULTS ?= results
# every shipped scenario, the DCM beside the reference filters
ESTIMATORS := --estimator dcm --estimator vqf --estimator fusion

# The accuracy gate: a short suite against the baseline committed in baselines/. An estimator
# change that makes any of these worse beyond the seed-to-seed spread fails `make test`.
# After an intended change of accuracy: `make baseline` and commit baselines/ci.json.
GATE_SUITE := scenarios/smoke-short.toml scenarios/bank-30-sustained.toml scenarios/s-turns.toml scenarios/turbulence-moderate.toml
GATE_ARGS := $(GATE_SUITE) --seeds 4 --estimator dcm --cache-dir build/cache

.PHONY: run test install c-test accuracy-gate baseline bench clean

run: install
	$(VENV)/bin/bench suite $(ESTIMATORS) --out $(RESULTS)

test: install c-test
	$(PY) -m pytest -q
	$(MAKE) accuracy-gate

accuracy-gate: install
	rm -rf build/accuracy
	$(VENV)/bin/bench suite $(GATE_ARGS) --out build/accuracy
	$(VENV)/bin/bench gate build/accuracy --baseline baselines/ci.json --markdown build/accuracy/gate.md --junit build/accuracy/gate.xml

baseline: install
	rm -rf build/baseline
	$(VENV)/bin/bench suite $(GATE_ARGS) --out build/baseline
	$(VENV)/bin/bench baseline save build/baseline -o baselines/ci.json

install: $(STAMP)

$(PY):
	$(PYTHON) -m venv $(VENV)
	$(PY) -m pip install -q --upgrade pip

$(STAMP): $(PY) pyproject.toml CMakeLists.txt $(C_SOURCES)
	$(PY) -m pip install -q "scikit-build-core>=0.10" "cmake>=3.18" "ninja>=1.11"
	$(PY) -m pip install -q --no-build-isolation -Cbuild-dir=build/wheel -e ".[test,reference]"
	touch $@

# The C library alone, in double and single precision, with its unit tests.
c-test: install
	$(VENV)/bin/cmake -S . -B build/c -G Ninja -DDCM_BUILD_TESTS=ON -DDCM_BUILD_PYTHON=OFF -DCMAKE_BUILD_TYPE=Release > /dev/null
	$(VENV)/bin/cmake --build build/c
	$(VENV)/bin/ctest --test-dir build/c --output-on-failure --no-tests=error

# Every benchmark, each printing its figures beside its reference in one run; the suite
# scaling one flies its own suites from an empty cache and takes longest.
BENCHMARKS = estimator_vs_vqf broad_accuracy gps_aiding mag_calibration gyro_offset_at_rest \
	recording_speed pipeline_vs_jsbsim suite_scaling
bench: install
	@failed=""; for b in $(BENCHMARKS); do echo "== benchmarks/$$b.py"; $(PY) benchmarks/$$b.py || failed="$$failed $$b"; done; \
	if [ -n "$$failed" ]; then echo "benchmarks that failed:$$failed"; exit 1; fi

clean:
	rm -rf build $(RESULTS)
