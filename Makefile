# Two commands on a fresh machine (Debian, Python 3.11): `make demo` and `make test`.
# Both build .venv from requirements.txt if it is missing or out of date.
PYTHON ?= python3
VENV   ?= .venv
PY     := $(VENV)/bin/python
STAMP  := $(VENV)/.aphi-installed
OUT    ?= out/demo
JOBS   ?= 2

.PHONY: demo test venv bench campaign clean

venv: $(STAMP)

$(STAMP): requirements.txt setup.py package.xml
	test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install -q --upgrade pip
	$(PY) -m pip install -q -r requirements.txt
	$(PY) -m pip install -q --no-deps --no-build-isolation -e .
	# AVX2 BLASFEO/HPIPM for the direct QP path (falls back to casadi's generic build if absent).
	$(PY) -m aphi_control.core.qp.vendor --dest $(VENV)/opt/hpipm || echo "aphi: AVX2 HPIPM not installed; the generic build in the casadi wheel will be used"
	touch $(STAMP)

# Byte-compile the package first: with PYTHONDONTWRITEBYTECODE set (as on the CI machines) every
# Python process would compile every module it imports from source again; a graph run starts
# eight of them (~0.1-0.15 CPU-s each).  Python reads a .pyc whatever that variable says.
PACKAGES := aphi aphi_base aphi_control aphi_faults aphi_msgs_doc aphi_ros aphi_sim
BYTECODE := $(PY) -m compileall -q -j $(JOBS) $(PACKAGES) > /dev/null

demo: $(STAMP)
	$(BYTECODE)
	$(PY) -m aphi.cli demo --out $(OUT)

test: $(STAMP)
	$(BYTECODE)
	$(PY) -m pytest -q -n $(JOBS) test

bench: $(STAMP)
	$(PY) -m aphi.cli bench

clean:
	rm -rf $(VENV) build install log out .pytest_cache
