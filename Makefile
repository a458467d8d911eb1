# visforce: two commands on a fresh machine.
#   make demo   bootstrap if needed, then run the paper-1 task in lockstep and write runs/<stamp>/
#               [CLOCK=realtime] [SEED=N: the sim's noise seed, 0] [SWEEP=FILE: a ROS 2 parameter
#               file merged over config/ for this run, e.g. one draw of a sweep (--params)]
#   make demo-sipvs  the paper-2 (SIPVS) graph: four laws on both tasks -> runs/<stamp>-sipvs/
#               [SWEEP=FILE] [TASKS=simulation,experiment] [METHODS=ibvs,pbvs,vs25d,sipvs]
#   make test   bootstrap if needed, then run the unit, node and integration tests
#   make sweep  a 100-draw Monte Carlo of paper 1 on a local Dask cluster -> runs/sweeps/paper1_mc/
#               [SPEC=config/sweeps/FILE.yaml] [WORKERS=N: the cores] [ADDRESS=tcp://host:8786]
SHELL := /bin/bash
.DEFAULT_GOAL := help
ENV := source scripts/env.sh &&
PYTEST_ARGS ?=
JOBS ?= 2

.PHONY: help bootstrap build test test-unit lint format clean distclean

help:
	@echo "make demo [CLOCK=realtime] | make demo-sipvs | make test | make compare | make reproduce-sipvs | make bench | make soak | make sweep | make sweep-bench | make lint"

bootstrap:
	@scripts/bootstrap.sh

build: bootstrap

# The pure-Python cores in parallel; the node and integration tests one at a time, since
# they time real DDS traffic between processes and two cores are easily oversubscribed; a
# node test that misses a DDS deadline on a loaded machine gets one rerun (a real bug fails twice).
test: lint
	@$(ENV) python -m pytest -m unit -n $(JOBS) -q $(PYTEST_ARGS) \
	  && python -m pytest -m "not unit" -q -rR --reruns 1 --reruns-delay 1 $(PYTEST_ARGS)

test-unit: bootstrap
	@$(ENV) python -m pytest -m unit $(PYTEST_ARGS)

# Style, the import contracts of pyproject.toml (against the sources, not the installed
# copies) and every package.xml against what its code imports.
SRC_PATH := $(subst $(eval) ,:,$(abspath $(filter-out src/visforce_msgs/,$(wildcard src/*/))))
lint: bootstrap
	@$(ENV) ruff check src test scripts && black --check -q src test scripts \
	  && PYTHONPATH="$(SRC_PATH):$$PYTHONPATH" lint-imports --no-cache \
	  && python scripts/check_package_deps.py && python scripts/gen_param_docs.py --check

format: bootstrap
	@$(ENV) black -q src test scripts && ruff check --fix -q src test scripts

clean:
	rm -rf build install log

distclean: clean
	rm -rf .venv

CLOCK ?= lockstep
SEED ?= 0
SWEEP ?=
TASKS ?=
METHODS ?=
.PHONY: demo compare reproduce-sipvs bench

demo: bootstrap
	@$(ENV) python -m visforce_bringup.demo --clock $(CLOCK) --seed $(SEED)$(if $(SWEEP), --params $(SWEEP))

compare: bootstrap
	@$(ENV) python -m visforce_bringup.compare --out runs/compare

reproduce-sipvs: bootstrap
	@$(ENV) python -m visforce_bringup.sipvs_reproduce --out runs/sipvs

bench: bootstrap
	@$(ENV) visforce run visforce_sim sim_bench && visforce run visforce_vision tracker_bench \
	  && visforce run visforce_bringup controller_bench && visforce run visforce_bringup servo_bench \
	  && visforce run visforce_vision point_tracker_bench && visforce run visforce_bringup eih_bench \
	  && visforce run visforce_runtime ipc_bench && visforce run visforce_sim contact_check \
	  && visforce run visforce_bringup realtime_bench --out runs/rtbench

# Monte Carlo / grid sweeps of the in-process episodes on Dask (visforce_bringup.sweep); a
# sweep that stops resumes from its table when started again
SPEC ?= config/sweeps/paper1_mc.yaml
WORKERS ?=
ADDRESS ?=
.PHONY: sweep sweep-bench
sweep: bootstrap
	@$(ENV) visforce sweep $(SPEC) --out runs/sweeps/$(basename $(notdir $(SPEC)))$(if $(WORKERS), --workers $(WORKERS))$(if $(ADDRESS), --address $(ADDRESS))

# the engine's cost per task and the speed-up of 40 draws on 1 and 2 workers against serial
sweep-bench: bootstrap
	@$(ENV) visforce run visforce_bringup sweep_bench --out runs/sweep_bench

# 10 minutes of the composed realtime graph with the recorder on (not part of `make test`)
.PHONY: soak
soak: bootstrap
	@$(ENV) python -m visforce_bringup.soak --out runs/soak

.PHONY: demo-sipvs
demo-sipvs: bootstrap
	@$(ENV) python -m visforce_bringup.sipvs_demo --out runs$(if $(SWEEP), --params $(SWEEP))$(if $(TASKS), --tasks $(TASKS))$(if $(METHODS), --methods $(METHODS))
