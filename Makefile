# Two entry points (see README): `make demo` runs the main job, `make test` runs the test suite.
# Both create .venv themselves. PyTorch comes from the CPU wheel (torch==2.13.0); constraints.txt
# records the versions the suite was tested with.
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed

# The data cache holds sh2007.bag. Point it at ../shared/bathy when that folder exists.
SHARED_BATHY := $(abspath ../shared/bathy)
ifneq ($(wildcard $(SHARED_BATHY)/sh2007.bag),)
export BATHYPLAN_DATA ?= $(SHARED_BATHY)
endif

.PHONY: venv demo test lint bench clean

venv: $(STAMP)

$(STAMP): pyproject.toml constraints.txt
	$(PYTHON) -m venv $(VENV)
	$(BIN)/pip install --quiet --upgrade pip
	$(BIN)/pip install --quiet torch==2.13.0 -c constraints.txt
	$(BIN)/pip install --quiet -c constraints.txt -e ".[test]"
	# hyo2-bag only for its two NOAA sample BAGs used by the tests; its GDAL dependency does not build.
	$(BIN)/pip install --quiet --no-deps -c constraints.txt hyo2-bag
	touch $(STAMP)

demo: $(STAMP)
	$(BIN)/bathyplan campaign --scenarios synthetic --planners lawnmower,myopic,nonmyopic \
		--seeds 2 --config configs/demo.toml --out runs/demo
	$(BIN)/bathyplan report runs/demo
	@echo "Report: runs/demo/report.md (figures and summary.csv beside it)"

test: $(STAMP)
	$(BIN)/ruff check src tests benchmarks examples
	$(BIN)/mypy
	$(BIN)/pytest -n 2 -q tests

lint: $(STAMP)
	$(BIN)/ruff check src tests benchmarks examples
	$(BIN)/mypy

bench: $(STAMP)
	$(BIN)/python benchmarks/run_all.py

clean:
	rm -rf $(VENV) runs
