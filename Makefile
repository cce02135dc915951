# The two commands of the README: `make run` (main job, small default) and `make test`.
VENV := .venv
PY := $(VENV)/bin/python

.PHONY: setup run test check check-kitchen gpu-check

$(VENV)/.installed: pyproject.toml scripts/setup.sh requirements/constraints.txt
	scripts/setup.sh

setup: $(VENV)/.installed

run: setup
	$(PY) -m wldm quickstart

test: setup
	$(PY) -m pytest tests -p no:cacheprovider --durations=15

check: setup
	$(PY) -m wldm.envs.check metaworld --episodes 10

check-kitchen: setup
	$(PY) -m wldm.envs.check kitchen --episodes 10

gpu-check: setup   # on a GPU machine first: every method in fp32 and bf16 on cuda, reloaded on the CPU, one episode each
	$(PY) bench/gpu_check.py --device cuda
