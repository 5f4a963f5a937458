# Everyday tasks. `make demo` and `make test` each set up everything they
# need on a fresh machine: the Mesa EGL packages (through apt, when missing
# and allowed) and a virtual environment in .venv.

PYTHON ?= python3
VENV   := .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.installed
DEMO   := demo
EGL_PACKAGES := libegl1 libegl-mesa0 libgl1-mesa-dri

.PHONY: demo test lint bench gpu-bundle gpu-check egl venv clean

demo: venv
	$(BIN)/lentimux sample --force $(DEMO)
	$(BIN)/lentimux render --color $(DEMO)/color_0001.png --depth $(DEMO)/depth_0001.png \
		-o $(DEMO)/panel.png --atlas $(DEMO)/quilt.png
	@echo "demo: panel image and quilt atlas are in $(DEMO)/ (exact views: $(DEMO)/view_0001_*.png)"

test: venv
	$(BIN)/python -m pytest

lint: venv
	$(BIN)/ruff check renderer server tests
	$(BIN)/ruff format --check renderer server tests
	$(BIN)/mypy

bench: venv
	$(BIN)/lentimux bench

venv: egl $(STAMP)

$(STAMP): pyproject.toml
	@$(PYTHON) -c 'import sys; sys.exit(sys.version_info < (3, 11))' || \
		{ echo "lentimux needs Python 3.11 or newer (PYTHON=$(PYTHON))"; exit 1; }
	$(PYTHON) -m venv $(VENV)
	$(BIN)/pip install --quiet --upgrade pip
	$(BIN)/pip install --quiet -e '.[dev]'
	@touch $@

# Mesa's EGL + llvmpipe: installed through apt when missing (as root, or with sudo).
egl:
	@if command -v dpkg >/dev/null 2>&1; then \
		if ! dpkg -s $(EGL_PACKAGES) >/dev/null 2>&1; then \
			echo "installing $(EGL_PACKAGES)"; \
			if [ "$$(id -u)" = 0 ]; then SUDO=; elif command -v sudo >/dev/null 2>&1; then SUDO=sudo; \
			else echo "missing $(EGL_PACKAGES): install them as root (apt-get install $(EGL_PACKAGES))"; exit 1; fi; \
			$$SUDO apt-get update -qq && DEBIAN_FRONTEND=noninteractive $$SUDO apt-get install -y -qq $(EGL_PACKAGES); \
		fi; \
	elif ! ldconfig -p 2>/dev/null | grep -q 'libEGL.so.1'; then \
		echo "no libEGL.so.1 found: install your distribution's Mesa EGL packages (Debian: $(EGL_PACKAGES))"; exit 1; \
	fi

# A folder to carry to a GPU host without network: wheels for Python 3.12 and
# the Debian EGL loader packages. Then on that host: `make gpu-check`.
gpu-bundle: venv
	rm -rf gpu-bundle && mkdir -p gpu-bundle/wheels gpu-bundle/debs
	$(BIN)/pip wheel --quiet --no-deps -w gpu-bundle/wheels .
	$(BIN)/pip download --quiet -d gpu-bundle/wheels --only-binary=:all: --python-version 3.12 \
		--platform manylinux2014_x86_64 --platform manylinux_2_28_x86_64 --platform manylinux_2_17_x86_64 \
		moderngl numpy OpenImageIO OpenEXR pydantic pydantic-settings fastapi uvicorn python-multipart \
		prometheus-client tqdm av pytest hypothesis httpx2 psutil
	cd gpu-bundle/debs && apt-get download libegl1 libglvnd0 2>/dev/null || echo "(no apt: EGL loader debs not bundled)"

gpu-check:
	.ci/gpu-check $(or $(OUT),gpu-results)

clean:
	rm -rf $(VENV) $(DEMO) eval-demo gpu-bundle gpu-results .pytest_cache
