# Hand-state classifier: grid search (CNN + LRCN, 2-fold CV on Dask) -> tables, best models,
# a rerun log of the best LRCN on the dataset's first episode, and the classifier benchmark.
CLF_HANDS := $(HANDS)
CLF_TABLES := $(REPORTS)/tables
CLF_MODELS := $(DERIVED)/models
# both families' model files (teleop and the simulation load the one chosen on real hands)
CLF_MODEL_FILES := $(addprefix $(CLF_MODELS)/,cnn.safetensors cnn.json lrcn.safetensors lrcn.json)
CLF_OUT := $(addprefix $(CLF_TABLES)/,cnn_top10.csv cnn_top10.md lrcn_top10.csv lrcn_top10.md \
  lrcn_seqlen.csv lrcn_seqlen.md cnn_grid.csv lrcn_grid.csv classifier_summary.json \
  deployed_models.json generalisation.json generalisation.csv) \
  $(CLF_MODEL_FILES)
# (with a classifier.generalisation section the grid also draws
# reports/figures/classifier_reliability.png, and real_open_palms.png when the real SR305
# palms of ../shared/data/real are present: optional, so not declared targets)
CLF_RRD := $(REPORTS)/rrd/classifier.rrd

# One search writes every table and both models (grouped target). Finished cells are kept in
# dataset/derived/grid/<profile>/ and skipped on the next run; records of an older dataset
# are discarded (--discard-stale) since the dataset is a prerequisite here. The folds the
# data allow are checked before any training (person-wise when episodes cannot be split).
$(CLF_OUT) &: $(CLF_HANDS)/index.parquet $(GRID_SRC) $(PROFILE_FILE) | $(INSTALLED)
	$(PY) -m pipeline grid --profile "$$PROFILE" --model all --hands $(CLF_HANDS) \
	  --tables $(CLF_TABLES) --models $(CLF_MODELS) --discard-stale

# The first episode of the hand dataset (its participant and episode ids come from the data).
$(CLF_RRD): $(CLF_MODELS)/lrcn.safetensors $(PREDICT_SRC) $(CLF_HANDS)/index.parquet
	$(PY) -m pipeline viz classifier --model $< --hands $(CLF_HANDS) --first-episode --out $@ \
	  --force

bench/results/classifier.json: bench/classifier.py $(BENCH_CLASSIFIER_SRC) $(PROFILE_FILE) \
    $(CLF_HANDS)/index.parquet | $(INSTALLED)
	$(PY) bench/classifier.py --hands $(CLF_HANDS) --out $@

.PHONY: grid classifier-rerun
grid: $(CLF_OUT) ## Classifier grid search: reports/tables/{cnn,lrcn}_top10, lrcn_seqlen, models
classifier-rerun: $(CLF_RRD) ## Rerun log of the best LRCN's P(closed) vs label on the first episode

ALL_TARGETS += $(CLF_OUT) $(CLF_RRD)
BENCH_TARGETS += bench/results/classifier.json

# Perception benchmark (docs/classifier.md): the deployed models on unseen people, other
# sensors, real SR305 palms; failed attempts of the simulated cohort.
bench/results/perception.json: $(BENCH_PERCEPTION_SRC) $(PROFILE_FILE) $(CLF_OUT) \
    $(DERIVED)/simulated/cohort.json | $(INSTALLED)
	$(PY) bench/perception.py --profile "$$PROFILE" --models $(CLF_MODELS) --hands $(CLF_HANDS) \
	  --simulated $(DERIVED)/simulated --out $@
BENCH_TARGETS += bench/results/perception.json

# Per-user hand calibration: the shipped threshold against refitting the output layer, on the
# same unseen people (docs/classifier.md).
bench/results/hand_adapt.json: $(BENCH_HAND_ADAPT_SRC) $(PROFILE_FILE) $(CLF_OUT) | $(INSTALLED)
	$(PY) bench/hand_adapt.py --profile "$$PROFILE" --models $(CLF_MODELS) --out $@
BENCH_TARGETS += bench/results/hand_adapt.json

# The same on the held-out draw of people of bench/perception.py (the simulate seed + 1000).
bench/results/hand_adapt_held_out.json: $(BENCH_HAND_ADAPT_SRC) $(PROFILE_FILE) $(CLF_OUT) \
    | $(INSTALLED)
	$(PY) bench/hand_adapt.py --profile "$$PROFILE" --models $(CLF_MODELS) --held-out --out $@
BENCH_TARGETS += bench/results/hand_adapt_held_out.json

# Ceiling of the cross-validated accuracy (docs/classifier.md): recipes with more epochs, with
# and without augmentation, on the paper's two folds. About 20 minutes on 2 cores, so it is
# its own target and not part of `make bench`.
bench/results/cv_ceiling.json: $(BENCH_CV_CEILING_SRC) $(PROFILE_FILE) $(CLF_HANDS)/index.parquet \
    | $(INSTALLED)
	$(PY) bench/cv_ceiling.py --profile "$$PROFILE" --hands $(CLF_HANDS) --out $@

.PHONY: bench-ceiling
bench-ceiling: bench/results/cv_ceiling.json ## The CV ceiling of the paper's crops (20 min)

# The LRCN's augmentation on real hands (docs/real-hands.md): the deployed LRCN recipe with
# whole-window and re-timed windows, on the paper's two folds and every real set. About
# 10 minutes on 2 cores: its own target, not part of `make bench`.
bench/results/lrcn_temporal.json: $(BENCH_LRCN_TEMPORAL_SRC) $(PROFILE_FILE) \
    $(CLF_HANDS)/index.parquet | $(INSTALLED)
	$(PY) bench/lrcn_temporal.py --profile "$$PROFILE" --hands $(CLF_HANDS) --out $@

.PHONY: bench-temporal
bench-temporal: bench/results/lrcn_temporal.json ## LRCN augmentations on real hands (10 min)
