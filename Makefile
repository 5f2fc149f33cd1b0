# welch-sim — run `make help` for the list of targets.
PYTHON ?= python3
VENV   := .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.installed
export MUJOCO_GL ?= egl

.DEFAULT_GOAL := help

.PHONY: help
help:  ## Show this help
	@grep -hE '^[a-zA-Z_-]+:.*?## ' $(MAKEFILE_LIST) | \
	  awk 'BEGIN {FS = ":.*?## "}; {printf "  \033[36m%-10s\033[0m %s\n", $$1, $$2}'

$(STAMP): pyproject.toml
	@test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -e '.[dev]'
	@touch $(STAMP)

.PHONY: setup
setup: $(STAMP)  ## Create .venv and install the project (only when missing or pyproject changed)

.PHONY: run
run: setup  ## Run the paper's main scenario; results under runs/paper/
	$(BIN)/welch-sim run paper

.PHONY: test
test: setup  ## Run the test suite (without tests marked slow)
	$(BIN)/python -m pytest -m "not slow" -q

.PHONY: test-all
test-all: setup  ## Run the whole test suite, slow physics runs included
	$(BIN)/python -m pytest -q

.PHONY: lint
lint: setup  ## Lint and check formatting with ruff
	$(BIN)/ruff check .
	$(BIN)/ruff format --check .

.PHONY: format
format: setup  ## Format the code with ruff
	$(BIN)/ruff format .
	$(BIN)/ruff check --fix .

.PHONY: models
models: setup  ## Regenerate the generated model files in models/welch/
	$(BIN)/python -m welch_sim.model.build

.PHONY: bench
bench: setup  ## Run the benchmarks; JSON in benchmarks/results/
	@for f in benchmarks/bench_*.py; do echo "== $$f"; $(BIN)/python $$f || exit 1; done

MUTATION_JOBS ?= 2

.PHONY: mutation
mutation: setup  ## Mutation testing of the safety-critical code (minutes; not in test); JSON in benchmarks/results/
	@$(BIN)/python -c "import mutmut" 2>/dev/null || $(BIN)/python -m pip install --quiet -e '.[dev,mutation]'
	$(BIN)/python benchmarks/mutation.py --jobs $(MUTATION_JOBS)

.PHONY: clean
clean:  ## Remove run outputs and caches (keeps .venv)
	rm -rf runs .pytest_cache .ruff_cache .hypothesis mutants
