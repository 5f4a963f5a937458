# Everyday tasks. `make demo` and `make test` each set up everything they
# need on a fresh machine: the Mesa EGL packages (through apt, when missing
# and allowed) and a virtual environment in .venv.

PYTHON ?= python3
VENV   := .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.installed
DEMO   := demo
EGL_PACKAGES := libegl1 libegl-mesa0 libgl1-mesa-dri libgl1

.PHONY: demo test lint bench gpu-bundle gpu-check egl venv clean

demo: venv
	$(BIN)/lentimux sample --force $(DEMO)
	$(BIN)/lentimux render --color $(DEMO)/color_0001.png --depth $(DEMO)/depth_0001.png \
		-o $(DEMO)/panel.png --atlas $(DEMO)/quilt.png
	@echo "demo: panel image and quilt atlas are in $(DEMO)/ (exact views: $(DEMO)/view_0001_*.png)"

# One test process per logical CPU: many tests wait on a lentimux process or on llvmpipe's
# threads, so two workers on two cores finish in about two thirds of the time of one.
# TEST_WORKERS=0 runs the suite in this process (for a debugger).
TEST_WORKERS ?= logical

test: venv
	$(BIN)/python -m pytest -n $(TEST_WORKERS)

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

# A folder to carry to a GPU host without network (under 64 MiB): wheels of the
# packages its image lacks, for its Python 3.12, at the versions this virtual
# environment holds (the image's numpy, pytest, hypothesis, psutil, tqdm, ... are
# used as they are), and the glvnd EGL/GL loader packages, unpacked there by
# .ci/gpu-check where the image has none. The NVIDIA driver's own EGL library
# comes from the host. Then on that host: `make gpu-check` (or `bash .ci/gpu-check DIR`).
GPU_HOST_WHEELS := annotated-doc annotated-types anyio av click fastapi glcontext h11 httpcore2 \
	httpx2 idna moderngl OpenEXR typing-extensions \
	OpenImageIO opentelemetry-api pydantic pydantic-core pydantic-settings python-dotenv \
	python-multipart starlette truststore typing-inspection uvicorn
GL_LOADER_DEBS := libegl1 libglvnd0 libopengl0 libgl1 libglx0 libgles2
gpu-bundle: venv
	rm -rf gpu-bundle && mkdir -p gpu-bundle/wheels gpu-bundle/gl
	$(BIN)/pip freeze --exclude-editable > gpu-bundle/constraints.txt
	$(BIN)/pip download --quiet --no-deps -d gpu-bundle/wheels --only-binary=:all: \
		--python-version 3.12 --implementation cp --platform manylinux_2_28_x86_64 \
		--platform manylinux_2_27_x86_64 --platform manylinux_2_17_x86_64 \
		--platform manylinux2014_x86_64 --platform manylinux1_x86_64 \
		-c gpu-bundle/constraints.txt $(GPU_HOST_WHEELS)
	mkdir -p /tmp/lentimux-apt/partial && cd gpu-bundle/gl && \
		apt-get -oAPT::Architecture=amd64 -oDir::State::Lists=/tmp/lentimux-apt update -qq && \
		apt-get -oAPT::Architecture=amd64 -oDir::State::Lists=/tmp/lentimux-apt download $(GL_LOADER_DEBS) \
		|| echo "(no apt: the GL loader packages are not bundled)"
	du -sh gpu-bundle

gpu-check:
	bash .ci/gpu-check $(or $(OUT),gpu-results)

clean:
	rm -rf $(VENV) $(DEMO) eval-demo gpu-bundle gpu-results .pytest_cache
