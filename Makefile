# Two commands do everything (see README.md):
#   make demo   set up .venv on first use, then run the main job on the embedded default
#   make test   set up .venv on first use, then run the whole test suite
# Other targets: make study (the offline reproduction of the paper's study), make fidelity (the
# paper's Table 6 reading by reading: docs/fidelity.md), make robustness (the README's robustness
# figures: docs/figures/), make adaptive-study (issue #22's study: docs/figures/law_study_*), make bench, make colcon-check, make clean.

PYTHON ?= python3
VENV   := .venv
BIN    := $(VENV)/bin
PKGS   := exo_dynamics exo_ros_common exo_gait_player exo_control exo_human exo_sim exo_study exo_bag exo_analysis exo_bringup
STAMP  := $(VENV)/.installed

# Every ROS process started from here stays on loopback. Tests give each worker its own
# ROS_DOMAIN_ID and log folder (test/conftest.py); the demo uses one of its own.
export ROS_AUTOMATIC_DISCOVERY_RANGE := LOCALHOST

# Real walking data beside the project (the fidelity audit's recordings).
GAIT   ?= ../shared/gait
FIDELITY_RECORDINGS := $(GAIT)/rajagopal2016_subject11noload_1.26ms-overground.csv \
	$(GAIT)/opensim_subject01_1.13ms-treadmill-g10dof.csv $(GAIT)/opensim_subject01_1.13ms-treadmill-g2392.csv

.PHONY: venv demo study fidelity robustness adaptive-study human-study test bench colcon-check clean

venv: $(STAMP)

$(STAMP): requirements.txt $(foreach p,$(PKGS),src/$(p)/setup.py src/$(p)/package.xml)
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --disable-pip-version-check -r requirements.txt
	$(BIN)/python -m pip install --quiet --disable-pip-version-check --no-deps --no-build-isolation \
		$(foreach p,$(PKGS),-e src/$(p))
	touch $@

# The node graph (gait player, recorder, and the plant and the controller in one process;
# exo-bringup --separate: four processes; lock-step simulated time) for PD, PD+G and CT on the
# embedded normative trajectory: one bag per law in bags/, then their metrics and figures
# (bags/<stamp>_analysis/).
demo: $(STAMP)
	$(BIN)/exo-bringup --bag-dir bags

# The paper's whole simulation study offline (7 conditions x 3 laws x 100 trials x 2 modes).
study: $(STAMP)
	$(BIN)/exo-experiment --out out/experiment

# The readings of the paper's protocol (reference mode, metric window, torque split, PD+G gravity
# sign) side by side on the normative trajectory and the shared recordings, 100 trials (about a
# minute here): out/fidelity/, then docs/fidelity.md.
fidelity: $(STAMP)
	$(BIN)/exo-experiment --audit --trials 100 --out out/fidelity --trajectory normative $(FIDELITY_RECORDINGS)
	cp out/fidelity/fidelity.md docs/fidelity.md

# The human-in-the-loop study of the README (issue #23 item 5): the five laws on the coupled plant
# over cuff stiffness x misalignment x human_effort at 1 and 2 kHz, 12 Monte Carlo trials per point; CSVs, tables
# (docs/figures/human_study.md) and figures in docs/figures/ (exo_study.human_study).
human-study: $(STAMP)
	mkdir -p docs/figures
	$(BIN)/python -m exo_study.human_study --trials 12 --out docs/figures

# The robustness figures of the README (issue #12): the stability map against rate and delay,
# the worst case over the pose space (issue #20: docs/figures/stability_workspace.*),
# then one sweep per factor (config/robustness/*.yaml: the three laws, M01, 20 trials per level),
# each sweep's figure copied to docs/figures/robustness_<factor>.png (about a minute here).
ROBUSTNESS := delay noise bandwidth armature mismatch velocity_estimate
# The study of the laws beyond the paper (issue #22 item 6; README "Which law when"):
# docs/figures/law_study_*.{csv,png} and adaptive_estimate.{csv,png}.
adaptive-study: $(STAMP)
	$(BIN)/python tools/adaptive_study.py --trials 10 --cycles 10 --out docs/figures

robustness: $(STAMP)
	mkdir -p docs/figures
	$(BIN)/exo-experiment --stability-map --figure docs/figures/stability_map.png
	$(BIN)/exo-experiment --stability-map --workspace --csv docs/figures/stability_workspace.csv \
		--figure docs/figures/stability_workspace.png > docs/figures/stability_workspace.txt
	cat docs/figures/stability_workspace.txt
	rm -rf out/robustness
	set -e; for f in $(ROBUSTNESS); do \
		$(BIN)/exo-experiment --sweep config/robustness/$$f.yaml --out out/robustness/$$f --serial --progress off; \
		factor=$$(sed -n 's/^  \([a-z_]*\):.*/\1/p' config/robustness/$$f.yaml | head -1); \
		cp out/robustness/$$f/sweep_$$factor.png docs/figures/robustness_$$f.png; \
		cp out/robustness/$$f/summary.csv docs/figures/robustness_$$f.csv; \
	done

test: $(STAMP)
	$(BIN)/python tools/warm_numba.py
	$(BIN)/python -m pytest

bench: $(STAMP)
	$(BIN)/python bench/bench_dynamics.py
	$(BIN)/python bench/bench_experiment.py
	$(BIN)/python bench/bench_sweep_dask.py
	$(BIN)/python bench/bench_step_costs.py
	$(BIN)/python bench/bench_graph.py
	$(BIN)/python bench/bench_bag.py
	$(BIN)/python bench/bench_analysis.py --minutes 10
	$(BIN)/python bench/bench_human.py

colcon-check: $(STAMP)
	$(BIN)/python tools/colcon_check.py

clean:
	rm -rf $(VENV) build install log .pytest_cache
