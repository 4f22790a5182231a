# Two commands set everything up on a fresh machine:
#   make demo   builds .venv and runs the main job on the embedded synthetic cell
#   make test   builds .venv and runs the test suite
PYTHON ?= python3
EXTRAS ?= dev,deep
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed-$(EXTRAS)
DEMO_DIR ?= demo-out

.PHONY: demo test lint bench clean mutation fuzz

$(STAMP): pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(BIN)/pip install -qq --upgrade pip
	$(BIN)/pip install -qq -e '.[$(EXTRAS)]'
	touch $(STAMP)

demo: $(STAMP)
	$(BIN)/pickeval demo --out $(DEMO_DIR)

# The suite on every core (pytest-xdist); tests that must not share a worker's time carry an
# xdist_group (tests/support/workers.py). TEST_WORKERS=0 runs it in one process.
TEST_WORKERS ?= auto
test: $(STAMP)
	$(BIN)/pytest -q -n $(TEST_WORKERS) --dist loadgroup

lint: $(STAMP)
	$(BIN)/ruff check pickeval tests bench
	$(BIN)/ruff format --check pickeval tests bench
	$(BIN)/mypy

bench: $(STAMP)
	$(BIN)/python bench/sim_throughput.py
	$(BIN)/python bench/ingest_throughput.py
	$(BIN)/python bench/features_throughput.py
	$(BIN)/python bench/evaluate_speed.py

# On demand, not in CI: both take minutes of both cores (run them niced on a shared machine).
TESTING_STAMP := $(VENV)/.installed-testing
$(TESTING_STAMP): pyproject.toml $(STAMP)
	$(BIN)/pip install -qq -e '.[$(EXTRAS),mutation,fuzz]'
	touch $(TESTING_STAMP)

# mutmut on the metrics, the split rules and the manifest, module by module with its own tests; prints
# the table. MUTATION_ARGS="--recheck" reruns the last survivors, "--modules power --max-minutes 30" a part.
MUTATION_ARGS ?=
mutation: $(TESTING_STAMP)
	nice -n 19 $(BIN)/python tools/mutation.py --survivors $(MUTATION_ARGS)

# atheris on the MCAP, ROS 1 and ROS 2 readers and metadata.yaml, FUZZ_SECONDS per format.
FUZZ_SECONDS ?= 60
fuzz: $(TESTING_STAMP)
	FUZZ_SECONDS=$(FUZZ_SECONDS) nice -n 19 $(BIN)/python fuzz/run.py

clean:
	rm -rf $(VENV) $(DEMO_DIR) .pytest_cache .mypy_cache .ruff_cache
