# The pipeline as a DAG of files: every target below is an artifact whose prerequisites are
# its inputs and the code that builds it. Phony names are aliases only. Stage rules live in
# mk/*.mk, one file per area, included in stage order; each appends its final artifacts to
# ALL_TARGETS / BENCH_TARGETS. The code prerequisites of each stage (<STAGE>_SRC) are
# generated from its command's import closure by tools/deps.py into $(DEPS_MK).
SHELL := bash
.SHELLFLAGS := -eu -o pipefail -c
MAKEFLAGS += --warn-undefined-variables --no-builtin-rules
.DELETE_ON_ERROR:
.SUFFIXES:
.DEFAULT_GOAL := help

## Profile of every stage: quick (default, minutes on 2 cores), paper, or path/to/profile.json
PROFILE ?= quick
## Seed of every stochastic stage
SEED ?= 0

PYTHON3 ?= python3
VENV := .venv
PY := $(VENV)/bin/python
INSTALLED := $(VENV)/.installed-stamp

include mk/vars.mk

# The heavy stages already use every core, so JOBS pays on machines with more cores than
# two. With JOBS > 1 each stage's output is printed when it ends.
## Stages that `make all` runs at once (default 1; more on machines with more cores)
JOBS ?= 1
$(if $(or $(call _drop,$(call _visible,$(JOBS)),0 1 2 3 4 5 6 7 8 9),$(filter 0%,$(JOBS)),\
  $(if $(JOBS),,empty)),$(error JOBS=$(JOBS): expected a whole number of stages, 1 or more))
ifeq ($(strip $(MAKECMDGOALS)),all)
ifneq ($(JOBS),1)
MAKEFLAGS += -j$(JOBS) --output-sync=target
endif
endif

# Every command, script and notebook kernel imports this checkout's packages, whatever
# package an environment has installed in development mode.
export PYTHONPATH := $(CURDIR)$(if $(filter undefined,$(origin PYTHONPATH)),,:$(PYTHONPATH))

# A profile is a name of pipeline/profiles/ or a path to a .json file.
PROFILE_FILE := $(if $(filter %.json,$(PROFILE)),$(PROFILE),pipeline/profiles/$(PROFILE).json)
$(call check_path,PROFILE,$(PROFILE))
ifeq ($(wildcard $(PROFILE_FILE)),)
$(error PROFILE=$(PROFILE): no profile file $(PROFILE_FILE) (expected quick, paper or a .json path))
endif
$(call check_word,SEED,$(SEED))

DATA := dataset
DERIVED := $(DATA)/derived
REPORTS := reports
## Folder for your own recordings (kept by every target, make clean included)
RECORDINGS := $(DATA)/recordings

ALL_TARGETS :=
BENCH_TARGETS :=
NOTICES :=

$(INSTALLED): pyproject.toml constraints.txt
	$(PYTHON3) -m venv $(VENV)
	$(VENV)/bin/pip install --quiet --upgrade pip
	$(VENV)/bin/pip install --quiet -c constraints.txt -e '.[dev]'
	touch $@

# Generated prerequisites: one <NAME>_SRC per stage, from the modules its command runs.
DEPS_MK := .deps/stages.mk
ENTRY := pipeline.__main__
STAGES := SYNTH=$(ENTRY),pipeline.synth.cli INGEST=$(ENTRY),pipeline.ingest.cli \
  VIZ=$(ENTRY),pipeline.viz.episode GRID=$(ENTRY),pipeline.classify.cli \
  PREDICT=$(ENTRY),pipeline.viz.classifier CALIBSYNTH=$(ENTRY),pipeline.calibration_synth.cli \
  CALIBRATE=$(ENTRY),pipeline.calibrate.cli COMPARE=$(ENTRY),pipeline.mapping_compare.cli \
  TELEOP=$(ENTRY),pipeline.teleop.cli SIMULATE=$(ENTRY),pipeline.simulate.cli \
  PARTICIPANT=analysis.__main__,analysis.participants STATS=analysis.__main__,analysis.stats \
  POWER=analysis.__main__,analysis.power \
  FIGURES=analysis.__main__,analysis.figures REPORT=analysis.__main__,analysis.report \
  NB_CROPS=notebooks/hand_crops.py NB_STUDY=notebooks/study_analysis.py \
  BENCH_INGEST=bench/ingest.py BENCH_CLASSIFIER=bench/classifier.py BENCH_TPS=bench/tps.py \
  BENCH_TELEOP=bench/teleop.py BENCH_IMPORT=bench/import.py BENCH_SIMULATE=bench/simulate.py \
  BENCH_PERCEPTION=bench/perception.py BENCH_HAND_ADAPT=bench/hand_adapt.py \
  BENCH_CV_CEILING=bench/cv_ceiling.py BENCH_LRCN_TEMPORAL=bench/lrcn_temporal.py \
  BENCH_ADVERSARIAL=bench/adversarial.py \
  BENCH_LIVE=bench/live.py
PROJECT_PY := $(shell find $(wildcard pipeline analysis study bench notebooks) -name '[!.]*.py' \
  -not -path '*/__pycache__/*' -not -path '*/.*')
# A dry run or a question (make -n, make -q) writes nothing, and Make would remake an included
# makefile even then: there the prerequisites are computed in memory instead.
ifneq ($(findstring n,$(filter-out --%,$(firstword $(MAKEFLAGS))))$(findstring \
  q,$(filter-out --%,$(firstword $(MAKEFLAGS)))),)
$(eval $(subst ;;,$(newline),$(shell $(PYTHON3) tools/deps.py --stdout $(STAGES))))
else
$(DEPS_MK): tools/deps.py Makefile $(PROJECT_PY)
	@$(PYTHON3) tools/deps.py --out $@ $(STAGES)
include $(DEPS_MK)
endif

# Stage order: data -> classifier -> mapping -> teleop -> simulation -> study report.
include mk/data.mk mk/classifier.mk mk/mapping.mk mk/teleop.mk mk/simulate.mk mk/report.mk

.PHONY: help install all test bench lint clean notices
help: ## List the targets in stage order, then the variables
	@awk 'FNR == 1 { file = FILENAME } /^[a-zA-Z_-]+:.*## / { split($$0, a, ":.*## "); \
	  if (!(a[1] in seen)) { seen[a[1]] = 1; printf "  \033[36m%-17s\033[0m %s\n", a[1], a[2] } }' \
	  mk/data.mk mk/classifier.mk mk/mapping.mk mk/teleop.mk mk/simulate.mk mk/report.mk Makefile
	@echo "variables (make VAR=value ...):"
	@awk '/^## / { doc = substr($$0, 4); next } /^[A-Z_]+ [?:]?=( |$$)/ && doc != "" { \
	  printf "  \033[36m%-17s\033[0m %s\n", $$1, doc } { doc = "" }' \
	  Makefile mk/data.mk mk/classifier.mk mk/mapping.mk mk/teleop.mk mk/simulate.mk mk/report.mk

install: $(INSTALLED) ## Create .venv and install the project with pinned dependencies

notices: ## Say which stages this run skips, and why
	@$(foreach n,$(NOTICES),echo $(call shell_quote,$(call notice_text,$(n)));) true

all: $(INSTALLED) $(ALL_TARGETS) notices ## Run every stage on PROFILE (default quick)

# The suite runs make itself: the variables exported to recipes (EPISODES, PROFILE, ...) must
# not reach those nested runs as if a user had set them.
TEST_UNSET := EPISODES EPISODES_ARG CALIBRATION_ARG PROFILE SEED ID FROM REPLACE JOBS
# Two workers (pytest-xdist), whole modules per worker so module fixtures are built once.
test: $(INSTALLED) ## Install and run the test suite
	$(VENV)/bin/lint-imports
	env $(addprefix -u ,$(TEST_UNSET)) $(PY) -m pytest -n 2 --dist loadscope

# Hostile input replayed against every command (a scratch project and a scratch copy of the
# repository in a temporary folder; nothing here is touched).
bench/results/adversarial.json: $(BENCH_ADVERSARIAL_SRC) tests/_fixtures_import.py \
    tests/_fixtures_data.py | $(INSTALLED)
	$(PY) bench/adversarial.py --out $@
BENCH_TARGETS += bench/results/adversarial.json

# The live loop over Cyclone DDS on 127.0.0.1: a publisher process at 30 Hz (512 x 424 depth)
# and teleop --live, 60 s, then the same episode replayed (docs/teleop.md, Running live).
bench/results/live.json: $(BENCH_LIVE_SRC) tests/_fixtures_teleop.py | $(INSTALLED)
	$(PY) bench/live.py --out $@
BENCH_TARGETS += bench/results/live.json

bench: $(INSTALLED) $(BENCH_TARGETS) ## Run the benchmarks: bench/results/*.json, docs/benchmarks.md
	$(PY) tools/benchmarks_md.py --out docs/benchmarks.md

lint: $(INSTALLED) ## Static checks
	$(VENV)/bin/ruff check .

# Never RECORDINGS nor dataset/participants: user data lives there.
clean: ## Remove generated data and reports (keeps .venv, dataset/recordings, participants)
	rm -rf $(DERIVED) $(REPORTS) bench/results .deps
