# Two commands set everything up on a fresh machine:
#   make demo   builds .venv and runs the main job on the embedded synthetic cell
#   make test   builds .venv and runs the test suite
PYTHON ?= python3
EXTRAS ?= dev,deep
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed-$(EXTRAS)
DEMO_DIR ?= demo-out

.PHONY: demo test lint bench clean

$(STAMP): pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(BIN)/pip install -qq --upgrade pip
	$(BIN)/pip install -qq -e '.[$(EXTRAS)]'
	touch $(STAMP)

demo: $(STAMP)
	$(BIN)/pickeval demo --out $(DEMO_DIR)

test: $(STAMP)
	$(BIN)/pytest -q

lint: $(STAMP)
	$(BIN)/ruff check pickeval tests bench
	$(BIN)/ruff format --check pickeval tests bench
	$(BIN)/mypy

bench: $(STAMP)
	$(BIN)/python bench/sim_throughput.py
	$(BIN)/python bench/ingest_throughput.py
	$(BIN)/python bench/features_throughput.py
	$(BIN)/python bench/evaluate_speed.py

clean:
	rm -rf $(VENV) $(DEMO_DIR) .pytest_cache .mypy_cache .ruff_cache
