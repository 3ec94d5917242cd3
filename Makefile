# geoauv: set up a virtual environment, run the main job, the tests, the benchmarks.
PYTHON ?= python3
VENV   ?= .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.installed

.PHONY: demo test bench lint clean

$(STAMP): pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -e ".[dev]"
	touch $(STAMP)

demo: $(STAMP)
	$(BIN)/geoauv mission run mission3 --truth lauv-as-built --rate 20 --control lqr --compare-open --out runs/mission3
	@echo "figures: runs/mission3/{flown,tracking_error,thrust_split,thrust,velocity_position,pose,tracking,path3d}.png"

test: $(STAMP)
	$(BIN)/python -m pytest

bench: $(STAMP)
	$(BIN)/python benchmarks/bench_simulate.py
	$(BIN)/python benchmarks/bench_missions.py
	$(BIN)/python benchmarks/bench_planner.py
	$(BIN)/python benchmarks/bench_identify.py
	$(BIN)/python benchmarks/bench_station.py
	$(BIN)/python benchmarks/bench_control.py

lint: $(STAMP)
	$(BIN)/ruff check src tests benchmarks

clean:
	rm -rf $(VENV) runs
