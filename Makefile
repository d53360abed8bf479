# The two commands: `make demo` and `make test`. Both create .venv when missing.
#
# torch is installed first, pinned, from the index pip uses (PyPI unless configured):
# what build that is depends on the platform — on Linux x86-64 PyPI serves the CUDA
# build (several GB), on macOS and Windows the CPU one. Pass TORCH_INDEX to install it
# from another index, e.g. PyTorch's CPU-only wheels:
#   make test TORCH_INDEX=https://download.pytorch.org/whl/cpu
PYTHON ?= python3
VENV ?= .venv
TORCH_VERSION ?= 2.13.0
TORCH_INDEX ?=
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed
DOCS_STAMP := $(VENV)/.installed-docs
TORCH_INDEX_FLAG := $(if $(TORCH_INDEX),--index-url $(TORCH_INDEX),)

.PHONY: demo test venv lint docs results-check clean

$(STAMP): pyproject.toml
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --upgrade pip
	$(BIN)/python -m pip install "torch==$(TORCH_VERSION)" $(TORCH_INDEX_FLAG)
	$(BIN)/python -m pip install -e ".[dev]"
	touch $(STAMP)

$(DOCS_STAMP): $(STAMP)
	$(BIN)/python -m pip install -e ".[docs]"
	touch $(DOCS_STAMP)

venv: $(STAMP)

lint: $(STAMP)
	$(BIN)/ruff check .

test: $(STAMP)
	$(BIN)/ruff check .
	$(BIN)/python -m pytest -q

demo: $(STAMP)
	$(BIN)/tire-env demo

# the documentation site into site/ (no network needed once installed)
docs: $(DOCS_STAMP)
	NO_MKDOCS_2_WARNING=1 $(BIN)/python -m mkdocs build --strict

# every cheap published figure rerun and compared with docs/results/ (what CI runs)
results-check: $(STAMP)
	$(BIN)/tire-env report --quick --check

clean:
	rm -rf $(VENV) build site *.egg-info
