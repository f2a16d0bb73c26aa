# Pose mapping (docs/mapping.md): calibration sessions -> per-participant maps with QA verdicts
# -> NA-PM vs TPS-PM measurements; TPS benchmark. With the synthetic default the sessions are
# generated; with EPISODES=DIR they are yours, read from CALIBRATION.
SYNTH_CALIBRATION := $(DERIVED)/calibration
## Folder of calibration sessions with EPISODES=DIR (default DIR/calibration)
CALIBRATION ?= $(if $(USER_DATA),$(EPISODES)/calibration,$(SYNTH_CALIBRATION))
$(call check_path,CALIBRATION,$(CALIBRATION))
MAPS := $(DERIVED)/maps
MAPPING_OUT := $(REPORTS)/mapping
MAPPING_FIGURE := $(REPORTS)/figures/napm_vs_tps.png

$(SYNTH_CALIBRATION)/manifest.json: $(CALIBSYNTH_SRC) $(PROFILE_FILE) | $(INSTALLED)
	$(PY) -m pipeline calibration-synth --out $(SYNTH_CALIBRATION) --profile "$$PROFILE" \
	  --seed "$$SEED"

calibration-synth: $(SYNTH_CALIBRATION)/manifest.json ## Synthetic calibration sessions (dataset/derived/calibration)

# Real participants' calibration recordings (dataset/participants/<id>/calibration*.mcap)
REAL_CALIBRATIONS := $(wildcard $(DATA)/participants/*/calibration*.mcap)
ifeq ($(USER_DATA),1)
CALIB_INPUTS := $(sort $(wildcard $(CALIBRATION)/*.mcap)) $(REAL_CALIBRATIONS)
CALIB_ARGS := $(CALIB_INPUTS)
else
CALIB_INPUTS := $(SYNTH_CALIBRATION)/manifest.json $(REAL_CALIBRATIONS)
CALIB_ARGS := $(SYNTH_CALIBRATION) $(REAL_CALIBRATIONS)
endif
# Mapping stages run when there is at least one calibration session to fit.
MAPPING_ON := $(if $(strip $(CALIB_INPUTS)),1)

# Every session given is calibrated; a rejected participant is recorded in qa.csv, not an
# error of the build. index.json lists exactly this run's maps. The deployed classifiers are
# adapted to each user's hand prompts (maps/<id>.hand.json), so they are inputs too.
$(MAPS)/index.json $(MAPPING_OUT)/qa.csv &: $(CALIB_INPUTS) $(CALIBRATE_SRC) $(PROFILE_FILE) \
    $(CLF_MODELS)/lrcn.safetensors $(CLF_MODELS)/cnn.safetensors | $(INSTALLED)
	$(file >$(DERIVED)/.calibration-files,$(subst $(space),$(newline),$(strip $(CALIB_ARGS))))
	xargs -d '\n' -a $(DERIVED)/.calibration-files $(PY) -m pipeline calibrate --maps $(MAPS) \
	  --reports $(MAPPING_OUT) --profile "$$PROFILE" --rrd-dir $(REPORTS)/rrd --exit-zero
	rm -f $(DERIVED)/.calibration-files

calibrate: $(MAPPING_OUT)/qa.csv ## Fit maps + QA for every calibration session (dataset/derived/maps)

$(MAPPING_OUT)/napm_vs_tps.json $(MAPPING_OUT)/napm_vs_tps.csv $(MAPPING_OUT)/napm_vs_tps.md \
  $(MAPPING_FIGURE) &: $(MAPS)/index.json $(COMPARE_SRC) $(PROFILE_FILE) | $(INSTALLED)
	$(PY) -m pipeline mapping-compare $(MAPS) --out-dir $(MAPPING_OUT) \
	  --figure $(MAPPING_FIGURE) --profile "$$PROFILE"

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
