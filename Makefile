# xrdt — make targets. `make demo` and `make test` work on a fresh machine.
PY      ?= python3.11
VENV    ?= .venv
BIN     := $(VENV)/bin
STAMP   := $(VENV)/.installed
OUT     ?= out

ROS2    := $(VENV)/.ros2
WEB     := src/xrdt/twin/web/index.html
WEB_SRC := $(wildcard web/src/*.js) web/index.html web/vite.config.js web/package-lock.json

.PHONY: setup ros2 web browser demo test bench bench-atlas bench-hub bench-fuzz lint format clean atlas-model

$(STAMP): pyproject.toml
	test -x $(BIN)/python || $(PY) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	# torch pinned explicitly: an unpinned torch pulls a multi-GB CUDA build.
	$(BIN)/python -m pip install --quiet torch==2.13.0
	$(BIN)/python -m pip install --quiet -e '.[dev,ray,onnx]'
	touch $(STAMP)

setup: $(STAMP) $(WEB)

# The ROS 2 Jazzy stack from PyPI and $(VENV)/bin/xrdt-ros2 (the robot bridge's real-ROS tests).
$(ROS2): $(STAMP) scripts/ros2-setup
	scripts/ros2-setup $(VENV)
	touch $(ROS2)

ros2: $(ROS2)

# The web client (three.js, roslibjs, IWER from npm; web/package-lock.json) built with vite into
# the package, where the hub serves it.
$(WEB): $(WEB_SRC)
	cd web && npm ci --no-audit --no-fund --loglevel=error && npx vite build --logLevel warn

web: $(WEB)

# Debian's Chromium for the browser tests (tests/twin/test_web_browser.py), if it is missing.
browser:
	scripts/browser-setup

demo: $(STAMP)
	$(BIN)/xrdt demo --out $(OUT)

test: $(STAMP) $(ROS2) $(WEB) browser
	$(BIN)/ruff check src tests benchmarks examples
	$(BIN)/ruff format --check src tests benchmarks examples
	$(BIN)/mypy src
	# Two workers for the two cores of the CI machine (tests/conftest.py gives each one thread).
	$(BIN)/python -m pytest -q -n 2 --dist worksteal

bench: $(STAMP)
	$(BIN)/python benchmarks/planner.py --out $(OUT)/bench

# The pretrained ATLAS run shipped in the package (docs/atlas_model.md), rebuilt from scratch:
# sessions with a robot, training, the closed-loop Σ_h(t); about 40 min on 2 cores.
atlas-model: $(STAMP)
	scripts/atlas-model $(VENV) $(OUT)/atlas-model

# ATLAS inference at the paper's size (random weights unless RUN= and DATA= are given).
bench-atlas: $(STAMP)
	$(BIN)/python benchmarks/atlas.py --out $(OUT)/bench_atlas $(if $(RUN),--run $(RUN)) $(if $(DATA),--data $(DATA))

# The twin hub under load (8 sim headsets, 60 s) and fuzzed (10^5 messages, 20 connections).
bench-hub: $(STAMP)
	$(BIN)/python benchmarks/hub.py --out $(OUT)/bench_hub $(if $(RUN),--atlas-run $(RUN))

bench-fuzz: $(STAMP)
	$(BIN)/python benchmarks/hub_fuzz.py --out $(OUT)/bench_fuzz

lint: $(STAMP)
	$(BIN)/ruff check src tests benchmarks examples
	$(BIN)/ruff format --check src tests benchmarks examples
	$(BIN)/mypy src

format: $(STAMP)
	$(BIN)/ruff check --fix src tests benchmarks examples
	$(BIN)/ruff format src tests benchmarks examples

clean:
	rm -rf $(VENV) $(OUT) build *.egg-info src/*.egg-info .pytest_cache web/node_modules src/xrdt/twin/web
