# Simulated task trials (pipeline/simulate/, docs/simulation.md): the default cohort as
# participant folders, the power analysis and TPS-NA summary, a rerun log of one attempt.
# The simulated people drive with the classifier trained on this run's hand dataset: of the
# models folder, the family chosen on real hands (--classifier FOLDER, docs/classifier.md).
SIM_DIR := $(DERIVED)/simulated
SIM_COHORT := $(SIM_DIR)/cohort.json
SIM_REPORTS := $(REPORTS)/simulation
# `simulate pool` writes the extra participants of the power analysis (participant folders in
# pool/ and, with compare_ideal, pool-ideal/); `analysis power` reads them with the cohort.
SIM_POOL := $(SIM_DIR)/pool/pool.json
SIM_POWER := $(addprefix $(SIM_REPORTS)/,power.csv power.json summary.json paper_power.json)
# paper_power.json reads the paper's participants' trials (their mixed model's variances)
SIM_PAPER_TRIALS := $(wildcard $(DATA)/participants/*/trials.csv)
SIM_MODEL := $(CLF_MODELS)
SIM_RRD := $(REPORTS)/rrd/trial_task3_tps.rrd

# cohort.json is written last, after the participant folders, records and maps.
$(SIM_COHORT): $(SIMULATE_SRC) $(PROFILE_FILE) $(CLF_MODEL_FILES) | $(INSTALLED)
	$(PY) -m pipeline simulate cohort --out $(SIM_DIR) --profile "$$PROFILE" --seed "$$SEED" \
	  --classifier $(SIM_MODEL)

$(SIM_POOL): $(SIM_COHORT) $(SIMULATE_SRC) $(PROFILE_FILE) | $(INSTALLED)
	$(PY) -m pipeline simulate pool --cohort $(SIM_DIR) --profile "$$PROFILE" \
	  --classifier $(SIM_MODEL)

$(SIM_POWER) &: $(SIM_POOL) $(SIM_COHORT) $(POWER_SRC) $(SIM_PAPER_TRIALS) $(PROFILE_FILE) \
    | $(INSTALLED)
	$(PY) -m analysis power --cohort $(SIM_DIR) --out $(SIM_REPORTS) --profile "$$PROFILE" \
	  --real $(DATA)/participants

# One attempt of the simulation's first participant (the command's default).
$(SIM_RRD): $(SIMULATE_SRC) $(PROFILE_FILE) $(CLF_MODEL_FILES) | $(INSTALLED)
	$(PY) -m pipeline simulate trial --task 3 --mapping TPS-PM --profile "$$PROFILE" \
	  --seed "$$SEED" --classifier $(SIM_MODEL) --rrd $@ --force

.PHONY: simulate simulate-power simulate-rerun
simulate: $(SIM_COHORT) ## Simulate the default cohort (dataset/derived/simulated/participants)
simulate-power: $(SIM_POWER) ## Simulated power pool, power analysis and TPS-NA summary (reports/simulation)
simulate-rerun: $(SIM_RRD) ## Rerun log of one simulated attempt (task 3, TPS-PM)

ALL_TARGETS += $(SIM_COHORT) $(SIM_POOL) $(SIM_POWER) $(SIM_RRD)

# Physics speed and agreement with the rules, the fit on one mapping's paper timings with its
# out-of-sample predictions (also reports/simulation/fit.*), failures of the fitted cohort.
bench/results/simulate.json: $(BENCH_SIMULATE_SRC) $(PROFILE_FILE) $(CLF_MODEL_FILES) | $(INSTALLED)
	$(PY) bench/simulate.py --out $@ --profile "$$PROFILE" --classifier $(SIM_MODEL)
BENCH_TARGETS += bench/results/simulate.json
