# The two commands of the README: `make demo` and `make test`. Both create .venv and install
# the pinned dependencies first, so they work on a fresh machine.
PYTHON ?= python3
VENV := .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.installed-stamp

.PHONY: install demo test bench clean

$(STAMP): pyproject.toml
	@# open3d's wheel links libusb-1.0, which a bare Debian machine lacks.
	@ldconfig -p | grep -q libusb-1.0 || { apt-get update -qq && apt-get install -y -qq libusb-1.0-0; }
	$(PYTHON) -m venv $(VENV)
	$(PY) -m pip install -q --upgrade pip
	$(PY) -m pip install -q -e '.[test]'
	touch $(STAMP)

install: $(STAMP)

demo: install
	$(VENV)/bin/goalscene demo

test: install
	$(PY) -m pytest -q -p no:cacheprovider tests

# The benchmarks (minutes, not part of the tests); figures go to bench/NOTES.md by hand.
bench: install
	$(PY) -m bench.planning
	$(PY) -m bench.motion
	$(PY) -m bench.likelihood --device cpu
	$(PY) -m bench.pose
	$(PY) -m bench.pose_host

clean:
	rm -rf $(VENV) *.egg-info
