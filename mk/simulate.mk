# Simulated task trials (pipeline/simulate/, docs/simulation.md): the default cohort as
# participant folders, the power analysis and TPS-NA summary, a rerun log of one attempt.
SIM_DIR := $(DERIVED)/simulated
SIM_COHORT := $(SIM_DIR)/cohort.json
SIM_REPORTS := $(REPORTS)/simulation
SIM_POWER := $(addprefix $(SIM_REPORTS)/,power.csv power.json summary.json)
SIM_MODEL := $(DERIVED)/models/lrcn.safetensors
SIM_RRD := $(REPORTS)/rrd/trial_sim01_task3_tps.rrd
# The stage's code and the parts it drives (classifier, maps, teleop conditioning, body, study
# schema) are prerequisites: a change in any of them changes the simulated trials.
SIM_SRC := $(call py_sources,pipeline/simulate) $(wildcard pipeline/simulate/data/*.json) \
  $(call py_sources,pipeline/mapping) $(call py_sources,pipeline/robot) \
  $(call py_sources,pipeline/teleop) $(call py_sources,pipeline/classify) \
  $(call py_sources,pipeline/synth) pipeline/hands.py analysis/schema.py \
  analysis/participants.py analysis/stats.py $(CORE_SRC)

# cohort.json is written last, after the participant folders, records and maps.
$(SIM_COHORT): $(SIM_SRC) $(SIM_MODEL) | $(INSTALLED)
	$(PY) -m pipeline simulate cohort --out $(SIM_DIR) --profile $(PROFILE) --seed $(SEED) \
	  --classifier $(SIM_MODEL)

$(SIM_POWER) &: $(SIM_COHORT) $(SIM_SRC) | $(INSTALLED)
	$(PY) -m pipeline simulate power --cohort $(SIM_DIR) --out $(SIM_REPORTS) \
	  --profile $(PROFILE) --classifier $(SIM_MODEL)

$(SIM_RRD): $(SIM_SRC) $(SIM_MODEL) pipeline/viz/trial.py | $(INSTALLED)
	$(PY) -m pipeline simulate trial --task 3 --mapping TPS-PM --participant sim01 \
	  --profile $(PROFILE) --seed $(SEED) --classifier $(SIM_MODEL) --rrd $@

.PHONY: simulate simulate-power simulate-rerun
simulate: $(SIM_COHORT) ## Simulate the default cohort (dataset/derived/simulated/participants)
simulate-power: $(SIM_POWER) ## Simulated power analysis and TPS-NA summary (reports/simulation)
simulate-rerun: $(SIM_RRD) ## Rerun log of one simulated attempt (sim01, task 3, TPS-PM)

ALL_TARGETS += $(SIM_COHORT) $(SIM_POWER) $(SIM_RRD)

# Physics speed and agreement with the rules, the fit on one mapping's paper timings with its
# out-of-sample predictions (also reports/simulation/fit.*), failures of the fitted cohort.
bench/results/simulate.json: bench/simulate.py $(SIM_SRC) | $(INSTALLED)
	$(PY) bench/simulate.py --out $@ --profile $(PROFILE) --classifier $(SIM_MODEL)
BENCH_TARGETS += bench/results/simulate.json
