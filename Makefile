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
# the second environment: the [ray] extra in its own clean venv (ray[rllib] pins
# gymnasium==1.2.2, so this is also the package on that Gymnasium; docs/distributed.md)
RAY_VENV ?= .venv-ray
RAY_BIN := $(RAY_VENV)/bin
RAY_STAMP := $(RAY_VENV)/.installed
TORCH_INDEX_FLAG := $(if $(TORCH_INDEX),--index-url $(TORCH_INDEX),)

.PHONY: demo test test-ray venv lint docs results-check clean

$(STAMP): pyproject.toml
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --upgrade pip
	$(BIN)/python -m pip install "torch==$(TORCH_VERSION)" $(TORCH_INDEX_FLAG)
	$(BIN)/python -m pip install -e ".[dev]"
	touch $(STAMP)

$(DOCS_STAMP): $(STAMP)
	$(BIN)/python -m pip install -e ".[docs]"
	touch $(DOCS_STAMP)

$(RAY_STAMP): pyproject.toml
	test -x $(RAY_BIN)/python || $(PYTHON) -m venv $(RAY_VENV)
	$(RAY_BIN)/python -m pip install --upgrade pip
	$(RAY_BIN)/python -m pip install "torch==$(TORCH_VERSION)" $(TORCH_INDEX_FLAG)
	$(RAY_BIN)/python -m pip install -e ".[ray,render]" "pytest>=7" "hypothesis>=6"
	touch $(RAY_STAMP)

venv: $(STAMP)

lint: $(STAMP)
	$(BIN)/ruff check .

test: $(STAMP)
	$(BIN)/ruff check .
	$(BIN)/python -m pytest -q

# the Ray tests (RLlib training, compare --ray, the sweep) on a local 2-CPU Ray instance,
# and a smoke of the package on the Gymnasium ray[rllib] pins
test-ray: $(RAY_STAMP)
	$(RAY_BIN)/python -c "import gymnasium, ray; print('gymnasium', gymnasium.__version__, '/ ray', ray.__version__)"
	$(RAY_BIN)/python -m pytest -q tests/test_ray.py tests/test_ray_env.py tests/test_envs.py

demo: $(STAMP)
	$(BIN)/tire-env demo

# the documentation site into site/ (no network needed once installed)
docs: $(DOCS_STAMP)
	NO_MKDOCS_2_WARNING=1 $(BIN)/python -m mkdocs build --strict

# every cheap published figure rerun and compared with docs/results/ (what CI runs)
results-check: $(STAMP)
	$(BIN)/tire-env report --quick --check

clean:
	rm -rf $(VENV) $(RAY_VENV) build site *.egg-info
