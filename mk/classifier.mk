# Hand-state classifier: grid search (CNN + LRCN, 2-fold CV on Dask) -> tables, best models,
# a rerun log of the best LRCN on one episode, and the classifier benchmark.
CLF_HANDS := $(DERIVED)/hands
CLF_TABLES := $(REPORTS)/tables
CLF_MODELS := $(DERIVED)/models
CLF_SRC := $(call py_sources,pipeline/classify) pipeline/windows.py $(CORE_SRC)
CLF_OUT := $(addprefix $(CLF_TABLES)/,cnn_top10.csv cnn_top10.md lrcn_top10.csv lrcn_top10.md \
  lrcn_seqlen.csv lrcn_seqlen.md cnn_grid.csv lrcn_grid.csv classifier_summary.json) \
  $(addprefix $(CLF_MODELS)/,cnn.safetensors cnn.json lrcn.safetensors lrcn.json)
CLF_RRD := $(REPORTS)/rrd/classifier_syn01_e1.rrd

# One search writes every table and both models (grouped target). Finished cells are kept in
# dataset/derived/grid/$(PROFILE)/ and skipped on the next run; records of an older dataset
# are discarded (--discard-stale) since the dataset is a prerequisite here.
$(CLF_OUT) &: $(CLF_HANDS)/index.parquet $(CLF_SRC) | $(INSTALLED)
	$(PY) -m pipeline grid --profile $(PROFILE) --model all --hands $(CLF_HANDS) \
	  --tables $(CLF_TABLES) --models $(CLF_MODELS) --discard-stale

$(CLF_RRD): $(CLF_MODELS)/lrcn.safetensors pipeline/viz/classifier.py $(CLF_HANDS)/index.parquet
	$(PY) -m pipeline predict --model $< --hands $(CLF_HANDS) --episode syn01_e1 --out $@

bench/results/classifier.json: bench/classifier.py $(CLF_SRC) $(CLF_HANDS)/index.parquet \
    | $(INSTALLED)
	$(PY) bench/classifier.py --hands $(CLF_HANDS) --out $@

.PHONY: grid classifier-rerun
grid: $(CLF_OUT) ## Classifier grid search: reports/tables/{cnn,lrcn}_top10, lrcn_seqlen, models
classifier-rerun: $(CLF_RRD) ## Rerun log of the best LRCN's P(closed) vs label on syn01_e1

ALL_TARGETS += $(CLF_OUT) $(CLF_RRD)
BENCH_TARGETS += bench/results/classifier.json

# Perception benchmark (docs/classifier.md): the deployed models on unseen people, other
# sensors, real SR305 palms; failed attempts of the simulated cohort.
bench/results/perception.json: bench/perception.py $(CLF_OUT) $(DERIVED)/simulated/cohort.json \
    | $(INSTALLED)
	$(PY) bench/perception.py --profile $(PROFILE) --models $(CLF_MODELS) --hands $(CLF_HANDS) \
	  --simulated $(DERIVED)/simulated --out $@
BENCH_TARGETS += bench/results/perception.json
