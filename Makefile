# Every target sets itself up: a virtual environment in .venv with the package
# installed editable with its test extras. Only python3 (with venv and pip) is needed.
PYTHON ?= python3
VENV ?= .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.installed-stamp
SCENE ?= scenes/paper.yaml
OUT ?= runs/demo
# MAVProxy without its declared requirements: they pull opencv-python (a second cv2
# beside the headless one) and VTK (570 MB) for map and 3D modules that a headless
# console never loads. What its console does load:
MAVPROXY := 'MAVProxy>=1.8,<2' 'pyserial>=3.5' 'pynmeagps>=1.0'

# Every test and the demo start dozens of processes: with the package's bytecode written
# beforehand they do not each compile it (PYTHONDONTWRITEBYTECODE may be set).
COMPILE := $(PY) -m compileall -q protocol ground_station uav_agent simulator

.PHONY: test test-fast test-unit test-process test-mission test-network demo bench clean

$(STAMP): pyproject.toml
	test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --disable-pip-version-check -e '.[test]'
	$(PY) -m pip install --quiet --disable-pip-version-check --no-deps $(MAVPROXY)
	touch $(STAMP)

test: $(STAMP)
	$(COMPILE)
	$(PY) -m pytest -q -n 2 --dist loadgroup --durations=15

test-fast: $(STAMP)
	$(PY) -m pytest -q -m "unit and not heavy" -n 2

test-unit: $(STAMP)
	$(PY) -m pytest -q -m unit -n 2

test-process: $(STAMP)
	$(PY) -m pytest -q -m process

test-mission: $(STAMP)
	$(PY) -m pytest -q -m mission

test-network: $(STAMP)
	$(PY) -m pytest -q -m network

demo: $(STAMP)
	$(COMPILE)
	$(VENV)/bin/mc-demo --scene $(SCENE) --out $(OUT) --lockstep

bench: $(STAMP)
	for b in benchmarks/*.py; do $(PY) $$b || exit 1; done

clean:
	rm -rf $(VENV) runs .pytest_cache
