# Data path: synthetic (or user) episodes -> hand crops -> rerun logs and the crops notebook.
SYNTH_EPISODES := $(DATA)/episodes
## Folder of hand episodes to ingest: the synthetic default, or EPISODES=path/to/recordings
EPISODES ?= $(SYNTH_EPISODES)
HANDS := $(DERIVED)/hands
SYNTH_SRC := $(call py_sources,pipeline/synth) pipeline/episode.py pipeline/rosmsg.py \
	pipeline/kinect.py
INGEST_SRC := pipeline/ingest.py pipeline/hands.py pipeline/episode.py pipeline/kinect.py
# Episodes to ingest, listed when the recipe runs (after synth has written them). The synthetic
# folder is represented by its manifest, rewritten whenever the episodes are; a user folder by
# its .mcap files themselves.
EPISODE_FILES = $(sort $(wildcard $(EPISODES)/*.mcap))
ifeq ($(EPISODES),$(SYNTH_EPISODES))
EPISODE_INPUTS := $(SYNTH_EPISODES)/manifest.json
else
EPISODE_INPUTS := $(sort $(wildcard $(EPISODES)/*.mcap))
endif

$(SYNTH_EPISODES)/manifest.json: $(SYNTH_SRC) $(PROFILE_FILE) | $(INSTALLED)
	$(PY) -m pipeline synth --out $(SYNTH_EPISODES) --profile $(PROFILE) --seed $(SEED)

synth: $(SYNTH_EPISODES)/manifest.json ## Generate the synthetic default episodes (dataset/episodes)

$(HANDS)/index.parquet: $(EPISODE_INPUTS) $(INGEST_SRC) $(PROFILE_FILE) | $(INSTALLED)
	$(PY) -m pipeline ingest $(EPISODE_FILES) --out $(HANDS) --profile $(PROFILE) --jobs 2

ingest: $(HANDS)/index.parquet ## Cut hand crops into dataset/derived/hands

RRD_DIR := $(REPORTS)/rrd
# The first episode of the folder (syn01_e1 for the synthetic default)
RRD_EPISODE := $(if $(filter $(SYNTH_EPISODES),$(EPISODES)),syn01_e1,$(basename $(notdir \
	$(firstword $(EPISODE_INPUTS)))))
EPISODE_RRD := $(RRD_DIR)/episode_$(RRD_EPISODE).rrd
$(EPISODE_RRD): $(EPISODE_INPUTS) pipeline/viz/episode.py pipeline/viz/cli.py $(INGEST_SRC)
	$(PY) -m pipeline viz episode $(EPISODES)/$(RRD_EPISODE).mcap --out $@ --every 2
	$(VENV)/bin/rerun rrd verify $@

rerun: $(EPISODE_RRD) ## Rerun log of an episode (reports/rrd/*.rrd); open with `rerun FILE`

NB_OUT := $(REPORTS)/notebooks
$(NB_OUT)/hand_crops.html: notebooks/hand_crops.py $(HANDS)/index.parquet
	@mkdir -p $(NB_OUT)
	$(VENV)/bin/jupytext --to ipynb --output $(NB_OUT)/hand_crops.ipynb $<
	$(VENV)/bin/jupyter nbconvert --to html --execute --ExecutePreprocessor.timeout=600 \
	  --output-dir $(NB_OUT) $(NB_OUT)/hand_crops.ipynb

crops-notebook: $(NB_OUT)/hand_crops.html ## Execute the hand-crops notebook into reports/notebooks

bench/results/ingest.json: bench/ingest.py $(INGEST_SRC) $(SYNTH_EPISODES)/manifest.json
	$(PY) bench/ingest.py --episodes $(SYNTH_EPISODES) --out $@

.PHONY: synth ingest rerun crops-notebook
ALL_TARGETS += $(HANDS)/index.parquet $(EPISODE_RRD) $(NB_OUT)/hand_crops.html
BENCH_TARGETS += bench/results/ingest.json

bench/results/import.json: bench/import.py tests/_fixtures_import.py \
	$(call py_sources,pipeline/importers) pipeline/episode.py pipeline/synth/episodes.py
	$(PY) bench/import.py --out $@
BENCH_TARGETS += bench/results/import.json
