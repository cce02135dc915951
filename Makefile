# The two commands of the README: `make run` (main job, small default) and `make test`.
VENV := .venv
PY := $(VENV)/bin/python

.PHONY: setup run test check check-kitchen

$(VENV)/.installed: pyproject.toml scripts/setup.sh requirements/constraints.txt
	scripts/setup.sh

setup: $(VENV)/.installed

run: setup
	$(PY) -m wldm quickstart

test: setup
	$(PY) -m pytest tests -p no:cacheprovider

check: setup
	$(PY) -m wldm.envs.check metaworld --episodes 10

check-kitchen: setup
	$(PY) -m wldm.envs.check kitchen --episodes 10
