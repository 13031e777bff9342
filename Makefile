# blimp_learning: everything installs into .venv from the pinned requirements files.
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed
# In-process tests keep DDS discovery on this host; see test/conftest.py.
export ROS_AUTOMATIC_DISCOVERY_RANGE ?= LOCALHOST

.PHONY: venv demo test bench lint clean

venv: $(STAMP)

$(STAMP): requirements.txt requirements-ros.txt requirements-foxglove.txt requirements-cluster.txt requirements-dev.txt setup.py package.xml
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -r requirements-dev.txt
	$(BIN)/python -m pip install --quiet --no-deps -e .
	$(BIN)/python -c "import rclpy, control, rosbags, mcap, foxglove, websockets"
	touch $(STAMP)

demo: $(STAMP)
	$(BIN)/blimp demo

# Two workers on the 2-core machine (pytest-xdist); each test holds its own DDS domain (test/conftest.py).
# Then the `solo` tests (processes, signals, timing) alone: beside the other worker two of them lost
# messages (the recorder's signal test, the cross-process replay). TEST_WORKERS=0: one process.
TEST_WORKERS ?= 2
test: $(STAMP)
	$(BIN)/python -m pytest -n $(TEST_WORKERS) -m "not solo" test
	$(BIN)/python -m pytest -m solo test

bench: $(STAMP)
	@set -e; for b in bench/bench_*.py; do echo "== $$b"; $(BIN)/python $$b; done

lint: $(STAMP)
	$(BIN)/python -m ruff check .

clean:
	rm -rf $(VENV) build *.egg-info

# Sample bags for the replay and eval tests (bags/README.md): a closed-loop sim run with the
# information-gain rule of config/learner.yaml (paper) and one with random targets, same seed and length.
.PHONY: samples
SAMPLES := bags/samples
samples: $(STAMP)
	rm -rf $(SAMPLES)/sim_ig $(SAMPLES)/sim_random
	mkdir -p $(SAMPLES)
	$(BIN)/blimp demo --duration 120 --rule paper --seed 6 --output $(SAMPLES)/sim_ig
	$(BIN)/blimp demo --duration 120 --rule random --seed 6 --output $(SAMPLES)/sim_random
	rm -f $(SAMPLES)/sim_*_learning_curve.png $(SAMPLES)/sim_*_model_map.png
	$(BIN)/blimp eval $(SAMPLES)/sim_ig --out $(SAMPLES)
	$(BIN)/blimp eval $(SAMPLES)/sim_random --out $(SAMPLES)
