# geoauv: set up a virtual environment, run the main job, the tests, the benchmarks.
PYTHON ?= python3
VENV   ?= .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.installed

.PHONY: demo test bench lint docs-check clean

# Set-up ends by compiling the numba kernels once (cached on disk), so that the first run
# reports the compiled times: a short closed-loop and an open-loop flight of mission 3.
$(STAMP): pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -e ".[dev]"
	@echo "compiling the numba kernels once (about a minute)"
	@warm=$$(mktemp -d) && \
	$(BIN)/geoauv mission run mission3 --truth lauv-as-built --compare-open --no-figures --out $$warm/a >/dev/null && \
	$(BIN)/geoauv mission run mission3 --rate 0 --control open --no-figures --out $$warm/b >/dev/null && \
	rm -rf $$warm
	touch $(STAMP)

demo: $(STAMP)
	$(BIN)/geoauv mission run mission3 --truth lauv-as-built --rate 20 --control lqr --compare-open --out runs/mission3
	@echo "figures: runs/mission3/{flown,tracking_error,thrust_split,thrust,velocity_position,pose,tracking,path3d}.png"

# The tests on both cores, then those on the wall clock (links, pages, the browser) alone.
test: $(STAMP)
	$(BIN)/python -m pytest -n 2 -m "not realtime"
	$(BIN)/python -m pytest -m realtime

bench: $(STAMP)
	$(BIN)/python benchmarks/bench_simulate.py
	$(BIN)/python benchmarks/bench_missions.py
	$(BIN)/python benchmarks/bench_planner.py
	$(BIN)/python benchmarks/bench_identify.py
	$(BIN)/python benchmarks/bench_station.py
	$(BIN)/python benchmarks/bench_control.py

docs-check: $(STAMP)
	$(BIN)/python tools/docs_check.py

lint: $(STAMP)
	$(BIN)/ruff check src tests benchmarks tools

clean:
	rm -rf $(VENV) runs
