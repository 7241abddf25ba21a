# Two commands do it all on a fresh machine:
#   make attack   - create .venv, install, then train the Kick-and-Defend adversary (the main job)
#   make test     - create .venv if needed, install, then run the test suite
# ZOO_ROOT=/path/to/agent-zoo reads the zoo weights from a local folder instead of downloading.
PYTHON ?= python3
VENV := .venv
ZOO_ROOT ?=
ARGS ?=
ZOO_ARG := $(if $(ZOO_ROOT),zoo.root=$(abspath $(ZOO_ROOT)),)

.PHONY: install attack test

# constraints.txt pins the exact tested versions (torch first: the CPU build of 2.13.0). The
# marl extra brings the foreign games (VMAS, PettingZoo's mpe2: pure Python but pygame-ce).
$(VENV)/.installed: pyproject.toml constraints.txt
	$(PYTHON) -m venv $(VENV)
	$(VENV)/bin/pip install --upgrade pip
	$(VENV)/bin/pip install -c constraints.txt torch
	$(VENV)/bin/pip install -c constraints.txt -e ".[test,marl]"
	touch $@

install: $(VENV)/.installed

attack: install
	$(VENV)/bin/python run.py +experiment=attack_kad $(ZOO_ARG) $(ARGS)

test: install
	$(VENV)/bin/python -m pytest -q
