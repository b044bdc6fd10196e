# Two commands do everything (see README.md):
#   make demo   set up .venv on first use, then run the main job on the embedded default
#   make test   set up .venv on first use, then run the whole test suite
# Other targets: make study (the offline reproduction of the paper's study), make bench,
# make colcon-check, make clean.

PYTHON ?= python3
VENV   := .venv
BIN    := $(VENV)/bin
PKGS   := exo_dynamics exo_ros_common exo_gait_player exo_control exo_sim exo_bag exo_analysis exo_bringup
STAMP  := $(VENV)/.installed

# Every ROS process started from here stays on loopback. Tests give each worker its own
# ROS_DOMAIN_ID and log folder (test/conftest.py); the demo uses one of its own.
export ROS_AUTOMATIC_DISCOVERY_RANGE := LOCALHOST

.PHONY: venv demo study test bench colcon-check clean

venv: $(STAMP)

$(STAMP): requirements.txt $(foreach p,$(PKGS),src/$(p)/setup.py src/$(p)/package.xml)
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --disable-pip-version-check -r requirements.txt
	$(BIN)/python -m pip install --quiet --disable-pip-version-check --no-deps --no-build-isolation \
		$(foreach p,$(PKGS),-e src/$(p))
	touch $@

# The node graph (gait player, controller, plant, recorder as separate processes, lock-step
# simulated time) for PD, PD+G and CT on the embedded normative trajectory: one bag per law in
# bags/, then their metrics and figures (bags/<stamp>_analysis/).
demo: $(STAMP)
	$(BIN)/exo-bringup --bag-dir bags

# The paper's whole simulation study offline (7 conditions x 3 laws x 100 trials x 2 modes).
study: $(STAMP)
	$(BIN)/exo-experiment --out out/experiment

test: $(STAMP)
	$(BIN)/python -m pytest

bench: $(STAMP)
	$(BIN)/python bench/bench_dynamics.py
	$(BIN)/python bench/bench_experiment.py
	$(BIN)/python bench/bench_graph.py
	$(BIN)/python bench/bench_bag.py
	$(BIN)/python bench/bench_analysis.py --minutes 10

colcon-check: $(STAMP)
	$(BIN)/python tools/colcon_check.py

clean:
	rm -rf $(VENV) build install log .pytest_cache
