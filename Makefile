# One-command set-up, build, tests, demo and benchmarks for the lcbf workspace.
PYTHON ?= python3
VENV := .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.requirements-installed
PACKAGES := src/lcbf_core src/lcbf_ros src/lcbf_tello

# Run the packages from source; the venv's prefix lets ament_index find the ROS messages.
export PYTHONPATH := $(subst $(eval) ,:,$(addprefix $(CURDIR)/,$(PACKAGES)))
export AMENT_PREFIX_PATH := $(CURDIR)/$(VENV)
# What a user's shell has after `source install/setup.bash`: the installed packages, not the sources.
INSTALLED := env -u PYTHONPATH bash -c '. install/setup.bash && exec "$$0" "$$@"'

.PHONY: setup build test bench demo demo-tello demo-unknown demo-swarm demo-tello-swarm sim reproduce navigation campaign unknown moving swarm soak certificates clean

setup: $(STAMP)

$(STAMP): requirements.txt constraints.txt
	test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --disable-pip-version-check -q -r requirements.txt
	touch $(STAMP)

build: setup
	$(VENV)/bin/colcon build --base-paths src --build-base build --install-base install

test: build
	$(PY) -m pytest; rc=$$?; if [ $$rc -eq 5 ]; then echo "pytest collected no tests"; exit 1; fi; exit $$rc

bench: build
	rc=0; for b in filter planner nodes sensing khz; do $(PY) bench/bench_$$b.py || rc=1; done; exit $$rc

soak: build
	LCBF_SOAK_SECONDS=1800 $(PY) -m pytest test/test_soak.py -s -p no:cacheprovider --timeout 2400

clean:
	rm -rf build install log out

reproduce: setup
	$(PY) scripts/reproduce.py && $(PY) scripts/navigation.py

navigation: setup
	$(PY) scripts/navigation.py

# The certificates of b shipped with lcbf_core (the start-up check reads them): rerun after changing a config's
# model, constants, lqr_q_diag, lqr_r_diag or b, a model's equations or certify.py.
certificates: setup
	rm -f src/lcbf_core/lcbf_core/certificates.json
	$(PY) -m lcbf_core.certificates --cache src/lcbf_core/lcbf_core/certificates.json --config config/*.yaml; \
	rc=$$?; [ $$rc -le 2 ] || exit $$rc      # every verdict is recorded; 3: a bad file

campaign: setup
	$(PY) scripts/campaign.py

unknown: setup
	$(PY) scripts/unknown.py

moving: setup
	$(PY) scripts/moving.py

swarm: setup
	$(PY) scripts/swarm.py

demo: build
	$(INSTALLED) $(PY) -m lcbf_ros.demo --out out/demo

demo-unknown: build
	$(INSTALLED) $(PY) -m lcbf_ros.demo --config $(CURDIR)/config/uav3d_unknown.yaml --out out/demo-unknown

demo-tello: build
	$(INSTALLED) $(PY) -m lcbf_tello.demo --out out/demo-tello

demo-swarm: build
	$(INSTALLED) $(PY) -m lcbf_ros.swarm_demo --out out/demo-swarm

demo-tello-swarm: build
	$(INSTALLED) $(PY) -m lcbf_tello.swarm_demo --out out/demo-tello-swarm

sim: setup
	$(PY) -m lcbf_core.cli --config config/uav3d_sim.yaml --out out/sim
