# laqbl_rl: every target that needs Python depends on `setup`, so each works on a fresh clone.
PY      := .venv/bin/python
STAMP   := .venv/.installed
ARGS    ?=
# pytest-xdist workers of `make test` (auto: one per CPU; 0: in this process, one test at a time); worksteal:
# an idle worker takes tests queued for a busy one (the rung-1 learning test alone runs ~4 min)
TEST_JOBS ?= auto

.PHONY: setup test smoke lint bench train-grid reproduce-grid evaluate-grid clean
setup: $(STAMP)

# (Re)installs only when pyproject.toml changed: the stamp is newer otherwise.
# torch==2.13.0 is pinned in pyproject.toml: pip takes the CPU build that lies on this machine's disk.
$(STAMP): pyproject.toml
	test -x $(PY) || python3 -m venv .venv
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet -e '.[dev,pipe,report,figures,sweep,video,inspect]'
	touch $(STAMP)

## tests, including the smoke trainings of every method (tests/test_smoke.py) and the pipe env's tests, which
## render: so `test` installs the Vulkan driver first (setup-pipe), like train-pipe, and Chromium for the
## inspection page's browser test (setup-inspect)
test: setup-pipe setup-inspect
	$(PY) -m pytest -q -n $(TEST_JOBS) --dist worksteal $(ARGS)

## a few thousand frames of each method: losses finite, metrics logged, checkpoint written
smoke: setup
	$(PY) -m pytest -q tests/test_smoke.py $(ARGS)

lint: setup
	$(PY) -m ruff check src tests recipes benchmarks

## throughput figures: LTL core, grid env and full stack, models, end-to-end training, pipe env
bench: setup-pipe
	$(PY) benchmarks/bench_ltl.py
	$(PY) benchmarks/bench_grid_env.py
	$(PY) benchmarks/bench_stack.py
	$(PY) benchmarks/bench_models.py
	$(PY) benchmarks/bench_train.py
	$(PY) benchmarks/bench_pipe.py

## the main job: full default training of LAQBL ("ours") on the grid; logs and checkpoint under runs/
train-grid: setup
	$(PY) recipes/train_grid.py $(ARGS)

## the paper's grid study (README "Reproducing the paper"): every (setting, method, seed) of recipes/sweep_grid.yaml
## trained and evaluated by Ray Tune, then the report; resumable. ARGS="seeds=[0,1] total_frames=100000" etc.
reproduce-grid: setup
	$(PY) recipes/reproduce_grid.py $(ARGS)

clean:
	rm -rf runs outputs .pytest_cache

# -- the pipe-inspection env (ManiSkill3/SAPIEN: the [pipe] extra and a Vulkan driver) -------------------------
.PHONY: setup-pipe train-pipe bench-pipe pipe-mosaic

## the [pipe] extra (also in `setup`; reinstalled here if a venv predates it) and, as root, the Vulkan driver
## (scripts/install_vulkan.sh: Mesa lavapipe >= 24 from bookworm-backports; a quick no-op when present or with
## NVIDIA). `test`, `bench` and the pipe targets depend on it, so each works on a fresh machine.
setup-pipe: setup
	$(PY) -c "import mani_skill, sapien" 2>/dev/null || $(PY) -m pip install --quiet -e '.[dev,pipe]'
	bash scripts/install_vulkan.sh

## full default training of LAQBL on the pipe-inspection task (recipes/config_pipe.yaml); runs/ as train-grid
train-pipe: setup-pipe
	$(PY) recipes/train_pipe.py $(ARGS)

## pipe env throughput: live rendering in one process and with worker processes, cached images
bench-pipe: setup-pipe
	$(PY) benchmarks/bench_pipe.py $(ARGS)

## docs/pipe_mosaic.png: the hand camera's view of all 24 cells, gauge normal and abnormal
pipe-mosaic: setup-pipe
	$(PY) scripts/pipe_mosaic.py $(ARGS)

# -- the inspection page: a human operator as the pipe scene's event detector (laqbl_rl.inspect) -----------------
.PHONY: setup-inspect inspect

## the [inspect] extra (also in `setup`; reinstalled here if a venv predates it) and, as root, Debian's chromium and
## chromium-driver for tests/test_inspect.py's browser test (scripts/install_chromium.sh: a quick no-op when present)
setup-inspect: setup
	$(PY) -c "import fastapi, uvicorn, selenium, httpx" 2>/dev/null || $(PY) -m pip install --quiet -e '.[inspect]'
	bash scripts/install_chromium.sh

## the page for a pipe checkpoint on http://127.0.0.1:8000/ : make inspect CHECKPOINT=runs/pipe_ours_seed0/checkpoint.pt
## (ARGS: --port, --host, --answer-timeout, --episodes, --step-delay, ...: python -m laqbl_rl.inspect --help)
inspect: setup-pipe
	@test -n "$(CHECKPOINT)" || { echo "usage: make inspect CHECKPOINT=<a pipe checkpoint.pt> [ARGS='--port 8001']"; exit 2; }
	$(PY) -m laqbl_rl.inspect --checkpoint $(CHECKPOINT) $(ARGS)
