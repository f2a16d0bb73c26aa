# Teleoperation loop (docs/teleop.md): the dataset's first episode whose participant has a map
# replayed through each pose map of that participant (TPS-PM and NA-PM) -> ROS 2 bag +
# latency/summary JSON + rerun log; latency benchmark on one core. The maps come from the
# calibration stage; when none of the episodes' participants has one, the replay is skipped
# with one line (and retried by the next make, as its files do not exist).
TELEOP_OUT := $(REPORTS)/teleop
# the models folder: teleop loads the family chosen there on real hands (docs/classifier.md)
TELEOP_MODEL := $(CLF_MODELS)
TELEOP_INPUTS := $(EPISODE_INPUTS) $(MAPS)/index.json $(CLF_MODEL_FILES)
TELEOP_RUNS := $(foreach m,tps napm,$(TELEOP_OUT)/replay_$(m).mcap)
TELEOP_ALL := $(TELEOP_RUNS) $(foreach m,tps napm,$(TELEOP_OUT)/replay_$(m).latency.json \
  $(TELEOP_OUT)/replay_$(m).summary.json $(REPORTS)/rrd/teleop_$(m).rrd)

# One run per map; the bag, its two JSON files and the rerun log are written together (with
# --force: Make owns these files). The episode files go to the command through a file and
# xargs, never through a shell string; each starts with ./ or / (LIST_EPISODES), since after
# --replay no `--` can mark where the options end.
$(TELEOP_OUT)/replay_%.mcap $(TELEOP_OUT)/replay_%.latency.json \
  $(TELEOP_OUT)/replay_%.summary.json $(REPORTS)/rrd/teleop_%.rrd: \
  $(TELEOP_INPUTS) $(TELEOP_SRC) $(PROFILE_FILE) | $(INSTALLED)
	$(LIST_EPISODES) > $(DERIVED)/.teleop-$*-files
	xargs -0 -a $(DERIVED)/.teleop-$*-files $(PY) -m pipeline teleop --maps $(MAPS) \
	  --classifier $(TELEOP_MODEL) --mapping $* --profile "$$PROFILE" --skip-unmapped \
	  --rrd $(REPORTS)/rrd/teleop_$*.rrd --out $(TELEOP_OUT)/replay_$*.mcap --force --replay
	rm -f $(DERIVED)/.teleop-$*-files

teleop: $(TELEOP_RUNS) ## Replay the first episode through TPS-PM and NA-PM (reports/teleop, reports/rrd)

# The folder's first two episodes, appended by xargs after --episodes.
bench/results/teleop.json: bench/teleop.py $(BENCH_TELEOP_SRC) $(TELEOP_INPUTS) \
    $(PROFILE_FILE) | $(INSTALLED)
	$(LIST_EPISODES) | head -z -n 2 | xargs -0 $(PY) bench/teleop.py --maps $(MAPS) \
	  --classifier $(TELEOP_MODEL) --profile "$$PROFILE" --out $@ --episodes

.PHONY: teleop
ifeq ($(MAPPING_ON),1)
ALL_TARGETS += $(TELEOP_ALL)
else
NOTICES += $(call notice,teleop: skipped: the replay needs a map of the episode's \
  participant and there are no calibration sessions)
endif
BENCH_TARGETS += bench/results/teleop.json
