# Data path: synthetic (or your own) episodes -> hand crops -> rerun logs and the crops notebook.
# Generated data lives under dataset/derived/; your recordings stay where you keep them
# (dataset/recordings/ is the documented place) and no target ever writes or deletes there.
SYNTH_EPISODES := $(DERIVED)/episodes
## Folder of hand episodes to ingest: the synthetic default, or EPISODES=path/to/recordings
EPISODES ?= $(SYNTH_EPISODES)
$(call check_path,EPISODES,$(EPISODES))
# What recipes give tools: EPISODES with ./ before a relative path
EPISODES_ARG := $(call safe_path,$(EPISODES))
export EPISODES EPISODES_ARG
HANDS := $(DERIVED)/hands
# USER_DATA is 1 when EPISODES names a folder of your own: no synthetic set is generated.
USER_DATA := $(if $(filter $(abspath $(SYNTH_EPISODES)),$(abspath $(EPISODES))),,1)
# The episodes of a folder of your own, one line per file: its name, size and time (names
# starting with '.', such as the temporary files of an interrupted import, are skipped). Read
# by the shell, never by Make: no file name becomes a prerequisite or Make text.
EPISODE_PRINTS = find -L "$$EPISODES_ARG" -maxdepth 1 -name '[!.]*.mcap' \
  -printf '%p %s %T@\n' | LC_ALL=C sort
ifeq ($(USER_DATA),1)
EPISODE_LIST_TEXT := $(shell EPISODES_ARG=$(call shell_quote,$(EPISODES_ARG)); \
  { $(EPISODE_PRINTS); } 2>/dev/null)
ifeq ($(strip $(EPISODE_LIST_TEXT)),)
$(error EPISODES=$(EPISODES): no .mcap episodes in this folder (see docs/episode-format.md))
endif
endif
# This run's dataset in words, for the stages' notices
DATASET_NAME := $(if $(USER_DATA),your episodes in $(EPISODES),the synthetic episodes)

$(SYNTH_EPISODES)/manifest.json: $(SYNTH_SRC) $(PROFILE_FILE) | $(INSTALLED)
	$(PY) -m pipeline synth --out $(SYNTH_EPISODES) --profile "$$PROFILE" --seed "$$SEED"

synth: $(SYNTH_EPISODES)/manifest.json ## Generate the synthetic episodes (dataset/derived/episodes)

# The list of ingested files is a prerequisite (a list file, mk/vars.mk): with EPISODES=DIR
# it holds the folder's episodes with their sizes and times, so adding, removing or changing
# an episode, or switching between EPISODES and the default, rebuilds the hand dataset and
# everything after it. The synthetic folder is listed by its manifest, which synth rewrites
# with the episodes (synth leaves no stale episode behind, so the folder's files are exactly
# the manifest's).
EPISODE_LIST := $(DERIVED)/episodes.list
EPISODE_INPUTS := $(EPISODE_LIST) $(if $(USER_DATA),,$(SYNTH_EPISODES)/manifest.json)
ifneq ($(USER_DATA),1)
EPISODE_LIST_TEXT := synthetic $(SYNTH_EPISODES)/manifest.json
endif
ifneq ($(strip $(file <$(EPISODE_LIST))),$(strip $(EPISODE_LIST_TEXT)))
$(EPISODE_LIST): FORCE
endif
EPISODE_LIST_CMD := $(if $(USER_DATA),$(EPISODE_PRINTS),echo $(EPISODE_LIST_TEXT))
$(EPISODE_LIST):
	+@$(if $(touching),$(call write_list,$(EPISODE_LIST_CMD)))
	@$(call write_list,$(EPISODE_LIST_CMD))

# The episode files, listed by the shell of a recipe when it runs (after synth has written
# them), NUL-separated in byte order, each starting with ./ or / (never taken for an option).
# Not Make's $(wildcard): it may answer from the folder listing it read before synth wrote
# the episodes (it did under `make -j`).
LIST_EPISODES = find -H "$$EPISODES_ARG" -maxdepth 1 -name '[!.]*.mcap' -print0 | LC_ALL=C sort -z

# The file names go to the command through a file and xargs, never through a shell string,
# after `--`.
$(HANDS)/index.parquet: $(EPISODE_INPUTS) $(INGEST_SRC) $(PROFILE_FILE) | $(INSTALLED)
	$(LIST_EPISODES) > $(DERIVED)/.ingest-files
	xargs -0 -a $(DERIVED)/.ingest-files $(PY) -m pipeline ingest --out $(HANDS) \
	  --profile "$$PROFILE" --jobs 2 --
	rm -f $(DERIVED)/.ingest-files

ingest: $(HANDS)/index.parquet ## Cut hand crops into dataset/derived/hands

RRD_DIR := $(REPORTS)/rrd
EPISODE_RRD := $(RRD_DIR)/episode.rrd
# The folder's first episode (whatever its participant is called): the one the episode log,
# the classifier log and the teleop replay show.
$(EPISODE_RRD): $(EPISODE_INPUTS) $(VIZ_SRC) | $(INSTALLED)
	$(LIST_EPISODES) | head -z -n 1 | xargs -0 -I '{}' $(PY) -m pipeline viz episode \
	  --out $@ --every 2 --force -- '{}'
	$(VENV)/bin/rerun rrd verify $@

rerun: $(EPISODE_RRD) ## Rerun log of the folder's first episode (reports/rrd/episode.rrd)

NB_OUT := $(REPORTS)/notebooks
$(NB_OUT)/hand_crops.html: notebooks/hand_crops.py $(NB_CROPS_SRC) $(HANDS)/index.parquet \
    | $(INSTALLED)
	@mkdir -p $(NB_OUT)
	$(VENV)/bin/jupytext --to ipynb --output $(NB_OUT)/hand_crops.ipynb $<
	$(VENV)/bin/jupyter nbconvert --to html --execute --ExecutePreprocessor.timeout=600 \
	  --output-dir $(NB_OUT) $(NB_OUT)/hand_crops.ipynb

crops-notebook: $(NB_OUT)/hand_crops.html ## Execute the hand-crops notebook into reports/notebooks

bench/results/ingest.json: bench/ingest.py $(BENCH_INGEST_SRC) $(SYNTH_EPISODES)/manifest.json
	$(PY) bench/ingest.py --episodes $(SYNTH_EPISODES) --out $@

.PHONY: synth ingest rerun crops-notebook
ALL_TARGETS += $(HANDS)/index.parquet $(EPISODE_RRD) $(NB_OUT)/hand_crops.html
BENCH_TARGETS += bench/results/ingest.json

bench/results/import.json: $(BENCH_IMPORT_SRC) tests/_fixtures_import.py | $(INSTALLED)
	$(PY) bench/import.py --out $@
BENCH_TARGETS += bench/results/import.json
