# lsmarm: every command a user types. Each target works from a fresh clone (it installs first).
PYTHON   ?= python3
VENV     ?= .venv
PY       := $(VENV)/bin/python
STAMP    := $(VENV)/.lsmarm-installed
OUT      ?= results
WORKERS  ?=
SEEDS    ?=
SCHEDULER ?=
AUTHOR_DATA ?= $(if $(wildcard ../shared/author-data),../shared/author-data,)
export LSMARM_AUTHOR_DATA ?= $(AUTHOR_DATA)
export MPLBACKEND ?= Agg

.PHONY: help install test test-slow demo thesis sweep chapter3 chapter4 chapter5 chapter6 chapter7 figures bench \
        equivalence spinnaker export clean mutants reliability spinnaker-env

help: ## list the targets
	@grep -E '^[a-z0-9-]+:.*## ' $(MAKEFILE_LIST) | sed -E 's/:.*## /\t/' | expand -t 14

$(STAMP): pyproject.toml native/CMakeLists.txt $(wildcard native/*.cpp native/*.hpp)
	@test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install -q --upgrade pip
	$(PY) -m pip install -q -e ".[test]"
	@touch $@

install: $(STAMP) ## create .venv (if missing) and install lsmarm with its test extra (builds the C++ kernel)

# sPyNNaker 7.4.1 needs its own Python 3.11 environment (created once, cached in $(SPINNAKER_VENV)/); make test
# maps both exported PyNN scripts on its virtual board and fails when the environment cannot be created
PYTHON311      ?= python3.11
SPINNAKER_VENV ?= .venv-spinnaker
SPINNAKER_PY   := $(SPINNAKER_VENV)/bin/python
SPINNAKER_STAMP := $(SPINNAKER_VENV)/.lsmarm-spynnaker-installed
SPINNAKER_PKGS := "spynnaker==1!7.4.1" "pynn==0.13.0" "numpy<2.4"

$(SPINNAKER_STAMP):
	@command -v $(PYTHON311) >/dev/null || { echo "error: $(PYTHON311) not found: the sPyNNaker environment needs Python 3.11 (PYTHON311=...)" >&2; exit 1; }
	rm -rf $(SPINNAKER_VENV)
	$(PYTHON311) -m venv $(SPINNAKER_VENV)
	$(SPINNAKER_PY) -m pip install -q --upgrade pip
	$(SPINNAKER_PY) -m pip install -q $(SPINNAKER_PKGS)
	@touch $@

spinnaker-env: $(SPINNAKER_STAMP) ## the separate Python 3.11 environment with sPyNNaker 7.4.1 (cached in .venv-spinnaker/)

test: install $(SPINNAKER_STAMP) ## the fast test suite and the sPyNNaker virtual-board mapping of both exported scripts (what CI runs)
	$(PY) -m pytest -q
	LSMARM_SPYNNAKER_PYTHON=$(abspath $(SPINNAKER_PY)) $(PY) -m pytest -q -m spinnaker tests/test_spinnaker_pynn.py

test-slow: install ## the slow tests make test leaves out (the kill-and-resume reliability probes)
	$(PY) -m pytest -q -m slow

mutants: install ## the mutation check: curated mutations of critical formulas, each must be caught (tests/mutants.py)
	$(PY) -m tests.mutants

demo: install ## quick chapter-5 demo: the square, parallel vs serial, reduced training
	$(PY) -m chapters.ch5 --demo --out $(OUT) $(if $(WORKERS),--workers $(WORKERS))

thesis: install ## every chapter (3-7) and the portability study at the thesis's counts, two commands at a time, each resuming, then the top-level report figures/thesis/report.{md,json}; SCHEDULER=tcp://host:8786 runs the trials on a Dask cluster
	$(PY) -m chapters.thesis --out $(OUT) $(if $(WORKERS),--workers $(WORKERS)) $(if $(SCHEDULER),--scheduler $(SCHEDULER))

sweep: install ## section 8.3's future work: 1,000 random reservoirs on the chapter-5 square (local pool, or SCHEDULER=tcp://host:8786): figures/sweep/ (rank correlations, held-out models, the best against the author's liquids, wall time and projection)
	$(PY) -m chapters.sweep --out $(OUT) $(if $(WORKERS),--workers $(WORKERS)) $(if $(SCHEDULER),--scheduler $(SCHEDULER))

chapter3: install ## chapter 3 at the thesis's counts (sets A-M, brian1.4 refractoriness): figures/ch3/; and the key rows with the thesis's text's hold: figures/ch3/hold/
	$(PY) -m chapters.ch3 --out $(OUT) $(if $(WORKERS),--workers $(WORKERS)) $(if $(SEEDS),--seeds $(SEEDS))
	$(PY) -m chapters.ch3 --hold --out $(OUT) $(if $(WORKERS),--workers $(WORKERS))

chapter4: install ## chapter 4 at the thesis's counts (+ a large run of 50 per line and our chapter-3 Set B): figures/ch4/ (report, figures 4.2-4.6, playback files); SEEDS=0,1,2 for per-seed conclusions
	$(PY) -m chapters.ch4 --out $(OUT) $(if $(WORKERS),--workers $(WORKERS)) $(if $(SEEDS),--seeds $(SEEDS))

chapter5: install ## chapter 5 at the thesis's trial counts (+ large runs): figures/ch5/ (our IK teacher), vrep-teacher/ and author-readouts/ with the author's data; SEEDS=0,1,2 for per-seed conclusions
	$(PY) -m chapters.ch5 --out $(OUT) $(if $(WORKERS),--workers $(WORKERS)) $(if $(SEEDS),--seeds $(SEEDS))
	@if [ -n "$$LSMARM_AUTHOR_DATA" ]; then \
	  $(PY) -m chapters.ch5 --teacher vrep --out $(OUT) $(if $(WORKERS),--workers $(WORKERS)) $(if $(SEEDS),--seeds $(SEEDS)) && \
	  $(PY) -m chapters.ch5 --readouts author --out $(OUT) $(if $(WORKERS),--workers $(WORKERS)); \
	else echo "(author data not found: skipping the V-REP-teacher run and the author-readout validation; set LSMARM_AUTHOR_DATA)"; fi

chapter6: install ## chapter 6 at the thesis's counts: figures/ch6/ (the author's ICONIP2016 readouts at A_noise 1.0 first, in author-readouts/, when the data is there); SEEDS=0,1,2 for per-seed conclusions
	@if [ -n "$$LSMARM_AUTHOR_DATA" ]; then \
	  $(PY) -m chapters.ch6 --readouts author --level-max 1.0 --out $(OUT) $(if $(WORKERS),--workers $(WORKERS)); \
	else echo "(author data not found: skipping the author-readout run; set LSMARM_AUTHOR_DATA)"; fi
	$(PY) -m chapters.ch6 --out $(OUT) $(if $(WORKERS),--workers $(WORKERS)) $(if $(SEEDS),--seeds $(SEEDS))

chapter7: install ## chapter 7 at the thesis's counts: figures/ch7/ (Tables 7.1-7.4, figures 7.3-7.7; readouts from chapter 6's result folder, trained there when absent; the author's ICONIP2016 readouts in author-readouts/ when the data is there); SEEDS=0,1,2 for per-seed conclusions
	@if [ -n "$$LSMARM_AUTHOR_DATA" ]; then \
	  $(PY) -m chapters.ch7 --readouts author --out $(OUT) $(if $(WORKERS),--workers $(WORKERS)); \
	else echo "(author data not found: skipping the author-readout run; set LSMARM_AUTHOR_DATA)"; fi
	$(PY) -m chapters.ch7 --out $(OUT) $(if $(WORKERS),--workers $(WORKERS)) $(if $(SEEDS),--seeds $(SEEDS))

figures: install ## regenerate the robot figures (chapter figures come with make chapterN)
	$(PY) -m lsmarm.robots.figures --out figures/robots

bench: install ## benchmarks: figures/bench/bench.json and a table
	$(PY) -m lsmarm.bench --out figures/bench

equivalence: install ## backend equivalence suite and report in figures/equivalence/
	$(PY) -m lsmarm.equivalence --out figures/equivalence

reliability: install ## result store and runner probes (SIGKILLs, concurrent writers, code changes, damaged files): figures/reliability/
	$(PY) -m lsmarm.reliability --out figures/reliability

spinnaker: install ## SpiNNaker portability study: paired float / fixed-point rows of the square (chip noise, host latency, packet loss; chapters 6-7 key levels), TOST verdicts, resources: figures/spinnaker/
	$(PY) -m chapters.portability --out $(OUT) --figures figures/spinnaker $(if $(WORKERS),--workers $(WORKERS))

export: install ## the trained square controller as a SpiNNaker description, the replay and live PyNN scripts and its resources in figures/spinnaker/export/
	$(PY) -m chapters.portability.export --out $(OUT) --figures figures/spinnaker/export $(if $(WORKERS),--workers $(WORKERS))

clean: ## remove the build, the venv, results and regenerated figures
	rm -rf build $(VENV) $(OUT) .pytest_cache .hypothesis
	find figures -mindepth 1 ! -name README.md -delete 2>/dev/null || true
	find . -name __pycache__ -type d -prune -exec rm -rf {} +
