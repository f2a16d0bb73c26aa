"""`make all EPISODES=DIR` on a folder of someone else's layout runs every stage to the end.

The folder holds one episode per person under names of its own and a calibration session of
the second person; a tiny profile passed by path keeps the run to a few minutes. The folds by
episode cannot be made, so the grid must say so and run person-wise folds; nothing synthetic
may be generated; the replay must show the folder's first episode whose participant has a
map, with that map.
"""

from __future__ import annotations

import json
import shutil
from dataclasses import replace
from pathlib import Path

import pytest
from _fixtures_make import REPO, copy_tree, make

from pipeline.episode import open_episode, read_episode, write_episode
from pipeline.mapping.calibsynth import synthesize as calibration_synth
from pipeline.mapping.config import MappingConfig
from pipeline.profiles import load_section_config
from pipeline.synth.cli import synthesize
from pipeline.synth.episodes import SynthConfig

TINY = REPO / "tests" / "data" / "tiny_profile.json"

pytestmark = [pytest.mark.slow,
              pytest.mark.skipif(shutil.which("make") is None, reason="GNU Make not installed")]


def recordings(root: Path) -> Path:
    """3 people x 1 episode, renamed `take-<k>-of-someone.mcap`; a calibration session of
    person 2 only (so the replay has to find the episode whose participant has a map)."""
    gen = root / "generated"
    synthesize(gen, SynthConfig(n_people=3, episodes_per_person=1, mean_frames=150), seed=5,
               jobs=2)
    recs = root / "my-recordings"
    recs.mkdir()
    for k, f in enumerate(sorted(gen.glob("*.mcap")), 1):
        shutil.copy(f, recs / f"take-{k}-of-someone.mcap")
    cal = root / "cal"
    calibration_synth(cal, load_section_config(str(TINY), "mapping", MappingConfig), n_people=1,
                      seed=5, jobs=1)
    (recs / "calibration").mkdir()
    second = open_episode(recs / "take-2-of-someone.mcap").meta.participant
    for k, f in enumerate(sorted(cal.glob("*.mcap")), 1):
        session = read_episode(f)
        write_episode(recs / "calibration" / f"session-{k}.mcap",
                      replace(session, meta=replace(session.meta, participant=second)))
    return recs


@pytest.mark.timeout(900)
def test_make_all_on_own_recordings_runs_to_the_end(tmp_path):
    tree = copy_tree(tmp_path / "repo", venv=True)
    shutil.copy(TINY, tree / "tiny.json")
    recs = recordings(tmp_path)
    mapped = open_episode(recs / "take-2-of-someone.mcap").meta.participant
    r = make(tree, "all", f"EPISODES={recs}", "PROFILE=tiny.json", check=True, timeout=850)
    log = r.stdout + r.stderr
    assert "cannot make 2 folds by episode" in log and "running person-wise folds only" in log
    assert "pipeline synth" not in log and "calibration-synth" not in log
    assert not (tree / "dataset" / "derived" / "episodes").exists()
    assert not (tree / "dataset" / "derived" / "calibration").exists()
    summary = json.loads((tree / "reports" / "tables" / "classifier_summary.json").read_text())
    assert list(summary["protocols"]) == ["person"]
    ingested = json.loads((tree / "dataset" / "derived" / "hands" / "ingest.json").read_text())
    assert sorted(Path(e["file"]).name for e in ingested["episodes"]) == \
        sorted(p.name for p in recs.glob("*.mcap"))
    maps = json.loads((tree / "dataset" / "derived" / "maps" / "index.json").read_text())
    assert list(maps["maps"]) == [mapped]
    for m in ("tps", "napm"):  # the first episode whose participant has a map
        replay = json.loads((tree / "reports" / "teleop" / f"replay_{m}.summary.json")
                            .read_text())
        assert replay["inputs"]["participant"] == mapped
        assert replay["inputs"]["source"].endswith("take-2-of-someone.mcap")
    page = (tree / "reports" / "study_report.html").read_text()
    assert f"your recordings in {recs}" in page
    assert f"your calibration sessions in {recs}/calibration" in page
    # the same run again does nothing; removing an episode rebuilds the hand dataset
    again = make(tree, "-n", "all", f"EPISODES={recs}", "PROFILE=tiny.json", check=True)
    assert "pipeline ingest" not in again.stdout and "pipeline grid" not in again.stdout
    sorted(recs.glob("*.mcap"))[-1].unlink()
    after = make(tree, "-n", "all", f"EPISODES={recs}", "PROFILE=tiny.json", check=True)
    assert "pipeline ingest" in after.stdout and "pipeline grid" in after.stdout
