# Pose mapping (docs/mapping.md): calibration sessions -> per-participant maps with QA verdicts
# -> NA-PM vs TPS-PM measurements; TPS benchmark. With the synthetic default the sessions are
# generated; with EPISODES=DIR they are yours, read from CALIBRATION.
SYNTH_CALIBRATION := $(DERIVED)/calibration
## Folder of calibration sessions with EPISODES=DIR (default DIR/calibration)
CALIBRATION ?= $(if $(USER_DATA),$(EPISODES)/calibration,$(SYNTH_CALIBRATION))
$(call check_path,CALIBRATION,$(CALIBRATION))
CALIBRATION_ARG := $(call safe_path,$(CALIBRATION))
export CALIBRATION_ARG
MAPS := $(DERIVED)/maps
MAPPING_OUT := $(REPORTS)/mapping
MAPPING_FIGURE := $(REPORTS)/figures/napm_vs_tps.png

$(SYNTH_CALIBRATION)/manifest.json: $(CALIBSYNTH_SRC) $(PROFILE_FILE) | $(INSTALLED)
	$(PY) -m pipeline calibration-synth --out $(SYNTH_CALIBRATION) --profile "$$PROFILE" \
	  --seed "$$SEED"

calibration-synth: $(SYNTH_CALIBRATION)/manifest.json ## Synthetic calibration sessions (dataset/derived/calibration)

# The sessions: with EPISODES=DIR those of CALIBRATION, else the synthetic folder (listed by
# its manifest); then the real participants' recordings,
# dataset/participants/<id>/calibration*.mcap. Names starting with '.' are skipped. The shell
# reads the folders, never Make: the list file CALIB_LIST (mk/vars.mk) holds each session
# file with its size and time, and is the prerequisite that stands for them.
_REAL_CALIB_FIND = find -L $(DATA)/participants -mindepth 2 -maxdepth 2 \
  -name 'calibration*.mcap' -not -path '$(DATA)/participants/.*'
CALIB_PRINTS = { $(if $(USER_DATA),if [ -d "$$CALIBRATION_ARG" ]; then find -L \
  "$$CALIBRATION_ARG" -maxdepth 1 -name '[!.]*.mcap' -printf '%p %s %T@\n'; fi;) \
  if [ -d $(DATA)/participants ]; then $(_REAL_CALIB_FIND) -printf '%p %s %T@\n'; fi; } \
  | LC_ALL=C sort
# The session files and folders given to calibrate, NUL-separated
LIST_CALIBRATIONS = { $(if $(USER_DATA),if [ -d "$$CALIBRATION_ARG" ]; then find -H \
  "$$CALIBRATION_ARG" -maxdepth 1 -name '[!.]*.mcap' -print0 | LC_ALL=C sort -z; \
  fi,printf '%s\0' $(SYNTH_CALIBRATION)); if [ -d $(DATA)/participants ]; then \
  $(_REAL_CALIB_FIND) -print0 | LC_ALL=C sort -z; fi; }
CALIB_LIST := $(DERIVED)/calibrations.list
CALIB_LIST_TEXT := $(shell CALIBRATION_ARG=$(call shell_quote,$(CALIBRATION_ARG)); \
  { $(CALIB_PRINTS); } 2>/dev/null)
ifneq ($(strip $(file <$(CALIB_LIST))),$(strip $(CALIB_LIST_TEXT)))
$(CALIB_LIST): FORCE
endif
$(CALIB_LIST):
	+@$(if $(touching),$(call write_list,$(CALIB_PRINTS)))
	@$(call write_list,$(CALIB_PRINTS))
CALIB_INPUTS := $(CALIB_LIST) $(if $(USER_DATA),,$(SYNTH_CALIBRATION)/manifest.json)
# Mapping stages run when there is at least one calibration session to fit.
MAPPING_ON := $(if $(USER_DATA),$(if $(strip $(CALIB_LIST_TEXT)),1),1)

# Every session given is calibrated; a rejected participant is recorded in qa.csv, not an
# error of the build. index.json lists exactly this run's maps. The deployed classifiers are
# adapted to each user's hand prompts (maps/<id>.hand.json), so they are inputs too.
$(MAPS)/index.json $(MAPPING_OUT)/qa.csv &: $(CALIB_INPUTS) $(CALIBRATE_SRC) $(PROFILE_FILE) \
    $(CLF_MODELS)/lrcn.safetensors $(CLF_MODELS)/cnn.safetensors | $(INSTALLED)
	$(LIST_CALIBRATIONS) > $(DERIVED)/.calibration-files
	xargs -0 -a $(DERIVED)/.calibration-files $(PY) -m pipeline calibrate --maps $(MAPS) \
	  --reports $(MAPPING_OUT) --profile "$$PROFILE" --rrd-dir $(REPORTS)/rrd --exit-zero --
	rm -f $(DERIVED)/.calibration-files

calibrate: $(MAPPING_OUT)/qa.csv ## Fit maps + QA for every calibration session (dataset/derived/maps)

$(MAPPING_OUT)/napm_vs_tps.json $(MAPPING_OUT)/napm_vs_tps.csv $(MAPPING_OUT)/napm_vs_tps.md \
  $(MAPPING_FIGURE) &: $(MAPS)/index.json $(COMPARE_SRC) $(PROFILE_FILE) | $(INSTALLED)
	$(PY) -m pipeline mapping-compare $(MAPS) --out-dir $(MAPPING_OUT) \
	  --figure $(MAPPING_FIGURE) --profile "$$PROFILE" --force

mapping-compare: $(MAPPING_OUT)/napm_vs_tps.json ## NA-PM vs TPS-PM table and figure (reports/mapping)

bench/results/tps.json: bench/tps.py $(BENCH_TPS_SRC) | $(INSTALLED)
	$(PY) bench/tps.py --out $@

.PHONY: calibration-synth calibrate mapping-compare
ifeq ($(MAPPING_ON),1)
ALL_TARGETS += $(MAPS)/index.json $(MAPPING_OUT)/qa.csv $(MAPPING_OUT)/napm_vs_tps.json \
  $(MAPPING_OUT)/napm_vs_tps.csv $(MAPPING_OUT)/napm_vs_tps.md $(MAPPING_FIGURE)
else
NOTICES += $(call notice,mapping: skipped: no calibration sessions in $(CALIBRATION)/ \
  (record them as docs/mapping.md says or set CALIBRATION=DIR))
endif
BENCH_TARGETS += bench/results/tps.json
