# Study data, statistics, figures, notebook and report (analysis/; docs/study.md).
#
# The report gathers the other stages' artifacts. Those that are final targets of their mk
# files (listed in ALL_TARGETS) become prerequisites through secondary expansion, so the
# report is rendered after them; those that already exist are prerequisites too, so the
# report re-renders when they change.

PARTICIPANTS := $(DATA)/participants
SIM_PARTICIPANTS := $(DERIVED)/simulated/participants
STUDY_STATS := $(REPORTS)/stats
STUDY_FIGURES := $(REPORTS)/figures/study_figures.json
STUDY_REPORT := $(REPORTS)/study_report.html
STUDY_NOTEBOOK := $(REPORTS)/notebooks/study_analysis.html
CLF_SUMMARY := $(REPORTS)/tables/classifier_summary.json

# The participant roots themselves are prerequisites: adding or removing a participant
# changes the folder's mtime even when the copied files are older than the report.
PARTICIPANT_INPUTS := $(wildcard $(PARTICIPANTS)) $(wildcard $(PARTICIPANTS)/*/*) \
  $(wildcard $(SIM_PARTICIPANTS)) $(wildcard $(SIM_PARTICIPANTS)/*/*)
STATS_OUT := $(addprefix $(STUDY_STATS)/,participants.json summary.json paired.json \
  likert.json paper.json paper_vs_run.json config.json outcomes.csv likert_answers.csv)
# Artifacts of the classifier, mapping and simulation stages that the report shows.
REPORT_ARTIFACTS := $(addprefix $(REPORTS)/,tables/cnn_top10.csv tables/lrcn_top10.csv \
  tables/lrcn_seqlen.csv tables/classifier_summary.json mapping/qa.csv \
  mapping/napm_vs_tps.csv mapping/napm_vs_tps.json figures/napm_vs_tps.png \
  simulation/power.csv simulation/power.json simulation/summary.json)
# What the report says about the data this run used (rewritten only when it changes).
RUN_INFO := $(DERIVED)/run.json
RUN_INFO_TEXT := {"dataset": "$(if $(USER_DATA),user,synthetic)", "calibration": \
  "$(CALIBRATION)", "episodes": \
  "$(EPISODES)", "profile": "$(PROFILE)", "seed": "$(SEED)", "skipped": [$(foreach \
  n,$(NOTICES),"$(subst ",',$(call notice_text,$(n)))",) null], "skipped_stages": [$(foreach \
  n,$(NOTICES),"$(firstword $(subst :, ,$(n)))",) null]}
ifneq ($(strip $(file <$(RUN_INFO))),$(strip $(RUN_INFO_TEXT)))
$(shell mkdir -p $(DERIVED))
$(file >$(RUN_INFO),$(RUN_INFO_TEXT))
endif

## Participant id for `make participant`
ID ?=
## Folder to copy the participant from, for `make participant`
FROM ?=
## Set to 1 to replace an existing participant, for `make participant`
REPLACE ?=
export ID FROM REPLACE

.SECONDEXPANSION:

$(STATS_OUT) &: $(PARTICIPANT_INPUTS) $(STATS_SRC) $(wildcard $(CLF_SUMMARY)) $(RUN_INFO) \
    $$(filter $(CLF_SUMMARY) $(DERIVED)/simulated/%,$$(ALL_TARGETS)) | $(INSTALLED)
	$(PY) -m analysis stats --real $(PARTICIPANTS) --simulated $(SIM_PARTICIPANTS) \
	  --classifier $(CLF_SUMMARY) --run-info $(RUN_INFO) --out $(STUDY_STATS)

$(STUDY_FIGURES): $(STATS_OUT) $(FIGURES_SRC) | $(INSTALLED)
	$(PY) -m analysis figures --stats $(STUDY_STATS) --out $(@D)

$(STUDY_REPORT): $(STATS_OUT) $(STUDY_FIGURES) $(REPORT_SRC) $(RUN_INFO) \
    $(wildcard $(REPORT_ARTIFACTS)) $$(filter $(REPORT_ARTIFACTS),$$(ALL_TARGETS)) | $(INSTALLED)
	$(PY) -m analysis report --reports $(REPORTS) --run-info $(RUN_INFO) --out $@

# Executed copy of the jupytext notebook; written under a temporary name, then renamed.
$(STUDY_NOTEBOOK): notebooks/study_analysis.py $(NB_STUDY_SRC) $(STATS_OUT) $(STUDY_FIGURES) \
    | $(INSTALLED)
	mkdir -p $(@D)
	$(VENV)/bin/jupytext --quiet --to ipynb -o $(@D)/study_analysis.ipynb $<
	$(VENV)/bin/jupyter nbconvert --log-level=WARN --to html --execute \
	  --output-dir $(@D) --output .study_analysis.tmp $(@D)/study_analysis.ipynb
	mv $(@D)/.study_analysis.tmp.html $@

.PHONY: study-stats study-figures report study-notebook participant
study-stats: $(STATS_OUT) ## Study statistics as JSON under reports/stats/
study-figures: $(STUDY_FIGURES) ## Study figures under reports/figures/study_*.png
report: $(STUDY_REPORT) ## The study report reports/study_report.html (re-renders on new data)
study-notebook: $(STUDY_NOTEBOOK) ## Execute notebooks/study_analysis.py into reports/notebooks/

# ID is checked by Make first (one line, exit 2); ID and FROM reach the command only through
# the environment, quoted, so no value can run a shell command.
participant: $(INSTALLED) ## Add a participant: make participant ID=p6 FROM=folder [REPLACE=1]
	$(if $(and $(ID),$(FROM)),,$(error usage: make participant ID=<id> FROM=<folder> [REPLACE=1]))
	$(call check_word,ID,$(ID))
	$(PY) -m analysis participant add --id "$$ID" --from "$$FROM" \
	  --root $(PARTICIPANTS) $${REPLACE:+--replace}

ALL_TARGETS += $(STUDY_REPORT) $(STUDY_NOTEBOOK)
