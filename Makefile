# One-command set-up: every target creates .venv and installs the project when needed.
PY ?= python3
VENV ?= .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed-stamp
OUT ?= out
TEST_WORKERS ?= 2

.PHONY: venv install test demo lint format typecheck campaign perf clean

$(STAMP): pyproject.toml
	test -x $(BIN)/python || $(PY) -m venv $(VENV)
	$(BIN)/python -m pip install -q --upgrade pip
	$(BIN)/python -m pip install -q -e '.[dev]'
	touch $(STAMP)

venv install: $(STAMP)

test: $(STAMP)
	-$(BIN)/python tests/fetch_pybullet_data.py  # pybullet_data arms for tests/test_all_arms.py; never fails the build
	MPLBACKEND=Agg $(BIN)/python tests/warm_kernels.py  # compile numba's kernels in one process first (docstring)
	MPLBACKEND=Agg $(BIN)/python -m pytest -q -n $(TEST_WORKERS)  # pytest-xdist; tests/conftest.py gives each worker its own kernel cache

demo: $(STAMP)
	MPLBACKEND=Agg $(BIN)/python examples/two_link.py --out $(OUT)/two_link
	MPLBACKEND=Agg $(BIN)/pinbarrier demo two-link --out $(OUT)/two_link_viz --quiet

lint: $(STAMP)
	$(BIN)/ruff format --check pinbarrier tests examples benchmarks
	$(BIN)/ruff check pinbarrier tests examples benchmarks

format: $(STAMP)
	$(BIN)/ruff format pinbarrier tests examples benchmarks
	$(BIN)/ruff check --fix pinbarrier tests examples benchmarks

typecheck: $(STAMP)
	$(BIN)/mypy pinbarrier

campaign: $(STAMP)
	$(BIN)/python benchmarks/safety_campaign.py

perf: $(STAMP)
	$(BIN)/python benchmarks/perf.py

clean:
	rm -rf $(VENV) $(OUT) .pytest_cache .ruff_cache .mypy_cache
