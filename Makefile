# Two commands matter: `make demo` and `make test`. Both set up .venv on first use.
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed
# The report's browser test renders every page in Debian's Chromium; installed once, as root.
CHROMIUM := /usr/bin/chromium

.PHONY: demo test bench lint clean

# Bytecode is compiled on every core (pip compiles on one), once: a run may not write it
# (PYTHONDONTWRITEBYTECODE), and the editable package gets none from pip; not of the libraries'
# own tests nor of the MAVLink dialects uwmarl does not read (nearly half the source). The numba kernels
# are compiled into their cache too, so no first run (or test process) compiles them.
$(STAMP): pyproject.toml setup.py uwmarl_cli/mavlink/_cscan.c
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet --no-compile -e '.[dev,dask]'
	$(BIN)/python -m compileall -q -j 0 -x '/tests?/|/pymavlink/dialects/v[12]0/(?!ardupilotmega)' $$($(BIN)/python -c 'import sysconfig; print(sysconfig.get_paths()["purelib"])') uwmarl_cli
	$(BIN)/python -m uwmarl_cli.precompile
	touch $(STAMP)

demo: $(STAMP)
	$(BIN)/uwmarl run --sweep -o demo-campaign

$(CHROMIUM):
	@if [ "$$(id -u)" != 0 ]; then echo "$(CHROMIUM) is missing; as root: apt-get install -y chromium" >&2; exit 1; fi
	DEBIAN_FRONTEND=noninteractive apt-get update -q
	DEBIAN_FRONTEND=noninteractive apt-get install -y -q chromium

# A module is one unit of work for a worker (its module-scoped fixtures are built once), handed out
# in the order conftest.py sorts them rather than by size.
test: $(STAMP) $(CHROMIUM)
	$(BIN)/python -m pytest -q -n auto --dist loadscope --no-loadscope-reorder

bench: $(STAMP)
	$(BIN)/python -m benchmarks

lint: $(STAMP)
	$(BIN)/ruff check uwmarl_cli tests datasets benchmarks
	$(BIN)/mypy

clean:
	rm -rf $(VENV) demo-campaign .pytest_cache .mypy_cache .ruff_cache
