# geoauv: set up a virtual environment, run the main job, the tests, the benchmarks.
PYTHON ?= python3
VENV   ?= .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.installed

.PHONY: demo test bench lint docs-check clean

# Set-up ends by compiling the numba kernels once (cached on disk), so that the first run
# reports the compiled times. Two processes side by side (each compiles kernels the other does
# not): the closed-loop flight of mission 3; the continuous proof, a plan (the planner's
# restoring forces) and a simulation from a thrust table. Both write in one scratch folder
# (set before the '&': "warm=... && { ... } &" ran the assignment in the background lane
# only, and the foreground flight wrote /a), removed whatever the runs' exit codes.
$(STAMP): pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -e ".[dev]"
	@echo "compiling the numba kernels once (a few minutes)"
	@warm=$$(mktemp -d) || exit 1; \
	{ $(BIN)/geoauv mission run mission3 --rate 0 --control open --no-figures --out $$warm/b && \
	  $(BIN)/geoauv plan --from 0,0,1,0,0,0 --to 2,1,1.5,0,10,90 --rate 0 --control open \
	      --no-figures --out $$warm/c && \
	  $(BIN)/geoauv simulate --start 0,0,2,0,0,0 --thrust-table examples/u.csv --duration 1 \
	      --out $$warm/d; } >/dev/null & lane=$$!; \
	$(BIN)/geoauv mission run mission3 --truth lauv-as-built --compare-open --no-figures --out $$warm/a >/dev/null; \
	main=$$?; wait $$lane; side=$$?; rm -rf "$$warm"; test $$main = 0 && test $$side = 0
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
	$(BIN)/python benchmarks/bench_startup.py
	$(BIN)/python benchmarks/bench_per_second.py --repeats 5 --samples 10

docs-check: $(STAMP)
	$(BIN)/python tools/docs_check.py

lint: $(STAMP)
	$(BIN)/ruff check src tests benchmarks tools

clean:
	rm -rf $(VENV) runs
