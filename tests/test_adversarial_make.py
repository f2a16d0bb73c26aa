"""Make against hostile values and file names: nothing runs, is deleted or written by mistake.

Each test runs GNU Make in a temporary copy of the build (tests/_fixtures_make.py). Where a
recipe must run, ``.venv/bin/python`` of the copy is a stand-in that only records its
arguments (one JSON list per call in ``calls.jsonl``), so what reaches a command is seen
without running a stage.
"""

from __future__ import annotations

import json
import os
import re
import shutil
import sys
from pathlib import Path

import pytest
from _fixtures_make import LAYOUT, copy_tree, make

pytestmark = pytest.mark.skipif(shutil.which("make") is None, reason="GNU Make not installed")

HANDS = "dataset/derived/hands/index.parquet"
STATS = "reports/stats/summary.json"
REPORT = "reports/study_report.html"

FAKE_PYTHON = """#!{python}
import json, sys
with open({log!r}, "a") as fh:
    fh.write(json.dumps(sys.argv[1:]) + "\\n")
"""


@pytest.fixture(scope="module")
def template(tmp_path_factory):
    """The build, copied once, with its generated prerequisites (.deps/) already written."""
    root = copy_tree(tmp_path_factory.mktemp("template") / "repo")
    make(root, "-q", "help")
    return root


@pytest.fixture()
def tree(template, tmp_path):
    """A copy of the build whose .venv/bin/python records its arguments instead of running."""
    root = tmp_path / "repo"
    shutil.copytree(template, root, symlinks=True)  # mtimes kept: .deps/ stays up to date
    fake = root / ".venv" / "bin" / "python"
    fake.parent.mkdir(parents=True)
    fake.write_text(FAKE_PYTHON.format(python=sys.executable, log=str(root / "calls.jsonl")))
    fake.chmod(0o755)
    return root


def calls(root: Path, clear: bool = False) -> list[list[str]]:
    log = root / "calls.jsonl"
    found = [json.loads(line) for line in log.read_text().splitlines()] if log.exists() else []
    if clear:
        log.unlink(missing_ok=True)
    return found


def call_of(root: Path, *command: str) -> list[str]:
    """The arguments after ``-m <command...>`` of the one recorded call of that command."""
    n = len(command)
    found = [c[1 + n:] for c in calls(root) if c[:1 + n] == ["-m", *command]]
    assert len(found) == 1, calls(root)
    return found[0]


def one_line_refusal(r, *words: str) -> None:
    assert r.returncode == 2, r.stdout + r.stderr
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1, r.stderr
    for w in words:
        assert w in lines[0], lines[0]


def episodes(folder: Path, *names: str) -> Path:
    folder.mkdir(parents=True, exist_ok=True)
    for name in names:
        (folder / name).write_bytes(b"episode")
    return folder


def snapshot(root: Path) -> dict[str, tuple[int, int]]:
    """Every path under ``root`` with its mtime (ns) and size, directories included."""
    out = {}
    for d, dirs, files in os.walk(root):
        for name in (*dirs, *files):
            st = (Path(d) / name).lstat()
            out[str((Path(d) / name).relative_to(root))] = (st.st_mtime_ns, st.st_size)
    return out


def up_to_date(root: Path) -> None:
    for d in LAYOUT:
        (root / d).mkdir(parents=True, exist_ok=True)
    make(root, "-t", "all", check=True)


# 1. User paths never reach a tool as an option -------------------------------------------

def test_an_episodes_folder_named_like_a_find_action_is_refused_and_deletes_nothing(tree):
    episodes(tree / "-delete", "ep.mcap")
    r = make(tree, "ingest", "EPISODES=-delete")
    one_line_refusal(r, "EPISODES=-delete", "'-'")
    for kept in ("Makefile", "mk/data.mk", "pipeline/__init__.py", "-delete/ep.mcap"):
        assert (tree / kept).exists(), f"{kept} was deleted"
    assert calls(tree) == []


def test_a_value_starting_with_a_dash_is_refused_in_one_line(tree):
    for var, args in (("CALIBRATION", ("-n", "all", "CALIBRATION=-delete")),
                      ("PROFILE", ("-n", "all", "PROFILE=-x.json")),
                      ("SEED", ("-n", "all", "SEED=-1")),
                      ("ID", ("participant", "ID=-x", "FROM=folder")),
                      ("FROM", ("participant", "ID=p9", "FROM=-x"))):
        one_line_refusal(make(tree, *args), f"{var}=-", "'-'")
    assert calls(tree) == []


def test_episode_files_reach_ingest_after_double_dash_with_dot_slash(tree):
    """A relative EPISODES is given as ./DIR; names with spaces, '$' or a leading '-' arrive
    whole; the hidden temporary files of an interrupted import are skipped."""
    names = ("a.mcap", "c d.mcap", "$(shell touch PWNED).mcap", "-e.mcap", ".a.1234.mcap")
    episodes(tree / "mine", *names)
    r = make(tree, "ingest", "EPISODES=mine")
    assert r.returncode == 0, r.stderr
    args = call_of(tree, "pipeline", "ingest")
    files = args[args.index("--") + 1:]
    assert files == sorted(f"./mine/{n}" for n in names if not n.startswith("."))
    assert not list(tree.rglob("PWNED*"))


def test_calibration_files_reach_calibrate_after_double_dash(tree):
    eps = episodes(tree / "mine", "a.mcap")
    episodes(eps / "calibration", "s1.mcap", "s 2.mcap", ".s3.99.mcap")
    episodes(tree / "dataset/participants/.p9", "calibration.mcap")  # hidden: not a participant
    r = make(tree, "calibrate", "EPISODES=mine")
    assert r.returncode == 0, r.stderr
    args = call_of(tree, "pipeline", "calibrate")
    assert args[args.index("--") + 1:] == ["./mine/calibration/s 2.mcap",
                                           "./mine/calibration/s1.mcap"]


def test_participant_id_and_folder_are_joined_to_their_options(tree):
    r = make(tree, "-n", "participant", "ID=p9", "FROM=some folder")
    assert r.returncode == 0, r.stderr
    assert '--id="$ID" --from="$FROM"' in r.stdout


# 2. File names are never Make code ---------------------------------------------------------

def test_a_participant_file_name_is_not_expanded_by_make(tree):
    (tree / "dataset/participants/p1/$(shell date>PWNED)").write_text("")
    for goal in ("study-stats", "report", "all"):
        r = make(tree, "-n", goal)
        assert r.returncode == 0, r.stderr
        assert not list(tree.rglob("PWNED")), f"make -n {goal} ran a file name"


def test_an_episode_file_name_is_not_expanded_by_make(tree):
    episodes(tree / "mine", "a.mcap", "$(shell touch PWNED).mcap", "$$(shell touch PWNED2).mcap")
    r = make(tree, "-n", "all", "EPISODES=mine")
    assert r.returncode == 0, r.stderr
    assert not list(tree.rglob("PWNED*"))


def test_file_names_with_spaces_do_not_break_the_report(tree):
    (tree / "dataset/participants/p1/notes of the day.txt").write_text("")
    (tree / "dataset/participants/p 7").mkdir()
    r = make(tree, "-n", "report")
    assert r.returncode == 0, r.stderr
    assert "analysis report" in r.stdout


def test_a_changed_participant_file_reruns_the_statistics_and_a_hidden_one_does_not(tree):
    up_to_date(tree)
    assert make(tree, "-q", STATS).returncode == 0
    (tree / "dataset/participants/p1/.trials.csv.tmp1234").write_text("partial")
    (tree / "dataset/participants/.p9").mkdir()
    assert make(tree, "-q", STATS).returncode == 0
    trials = tree / "dataset/participants/p1/trials.csv"
    trials.write_text(trials.read_text() + "\n")
    assert make(tree, "-q", STATS).returncode == 1
    assert make(tree, "-q", REPORT).returncode == 1


# 3. Booleans -------------------------------------------------------------------------------

def test_replace_is_a_boolean(tree):
    for value, replace in (("0", False), ("no", False), ("NO", False), ("", False),
                           ("1", True), ("yes", True), ("Yes", True)):
        r = make(tree, "participant", "ID=p9", "FROM=folder", f"REPLACE={value}")
        assert r.returncode == 0, r.stderr
        args = call_of(tree, "analysis", "participant", "add")
        assert ("--replace" in args) is replace, (value, args)
        calls(tree, clear=True)


def test_replace_other_than_a_boolean_is_refused(tree):
    for value in ("maybe", "true", "2", "1 1", "$(shell touch PWNED)"):
        r = make(tree, "participant", "ID=p9", "FROM=folder", f"REPLACE={value}")
        one_line_refusal(r, "REPLACE=", "expected 1, 0, yes or no")
    assert calls(tree) == [] and not list(tree.rglob("PWNED"))


# 4. A dry run or a refused make writes nothing ----------------------------------------------

def test_dry_runs_and_refused_makes_write_nothing(tree, tmp_path):
    up_to_date(tree)
    mine = episodes(tmp_path / "mine", "a.mcap", "b.mcap")
    assert make(tree, "-q", HANDS).returncode == 0
    before = snapshot(tree)
    assert make(tree, "-n", "all").returncode == 0
    assert make(tree, "-n", "all", f"EPISODES={mine}").returncode == 0
    (tree / "dataset/participants/p1/trials.csv").touch()
    before["dataset/participants/p1/trials.csv"] = snapshot(tree)[
        "dataset/participants/p1/trials.csv"]
    assert make(tree, "-n", "all").returncode == 0
    one_line_refusal(make(tree, "-n", "calibrate", f"EPISODES={mine}", "CALIBRATION=a;b"),
                     "CALIBRATION=")
    one_line_refusal(make(tree, "-n", "calibrate", f"EPISODES={tmp_path / 'none'}"),
                     "no .mcap episodes")
    one_line_refusal(make(tree, "all", f"EPISODES={mine}", "PROFILE=nope"), "PROFILE=")
    one_line_refusal(make(tree, "participant", "ID=p9", "FROM=x", f"EPISODES={mine}",
                          "REPLACE=maybe"), "REPLACE=")
    assert snapshot(tree) == before
    assert make(tree, "-q", HANDS).returncode == 0


def test_list_files_are_written_by_their_recipes_only_when_they_change(tree):
    listed = tree / "dataset/derived/episodes.list"
    run_info = tree / "dataset/derived/run.json"
    r = make(tree, "dataset/derived/episodes.list", "dataset/derived/run.json")
    assert r.returncode == 0, r.stderr
    assert listed.read_text().split() == ["synthetic", "dataset/derived/episodes/manifest.json"]
    assert json.loads(run_info.read_text())["dataset"] == "synthetic"
    times = listed.stat().st_mtime_ns, run_info.stat().st_mtime_ns
    make(tree, "dataset/derived/episodes.list", "dataset/derived/run.json", check=True)
    assert (listed.stat().st_mtime_ns, run_info.stat().st_mtime_ns) == times
    assert not list(listed.parent.glob("*.tmp"))


# 5. Names starting with '.' are skipped ----------------------------------------------------

def test_a_folder_of_hidden_episodes_only_has_no_episodes(tree, tmp_path):
    eps = episodes(tmp_path / "mine", ".x.1234.mcap")
    one_line_refusal(make(tree, "-n", "all", f"EPISODES={eps}"), "no .mcap episodes")


# 6. Make owns its file targets: the commands writing one file get --force ----------------

def test_commands_writing_a_file_target_get_force_and_folder_commands_do_not(tree):
    r = make(tree, "-n", "all")
    assert r.returncode == 0, r.stderr
    commands = r.stdout.replace("\\\n", " ").splitlines()

    def command(pattern: str) -> str:
        found = [c for c in commands if re.search(pattern, c)]
        assert len(found) == 1, (pattern, found)
        return found[0]

    for pattern in (r"pipeline viz episode", r"pipeline viz classifier", r"pipeline simulate trial",
                    r"pipeline mapping-compare", r"analysis report", r"--mapping tps ",
                    r"--mapping napm "):
        assert re.search(r" --force( |$)", command(pattern)), command(pattern)
    for pattern in (r"pipeline ingest", r"pipeline grid", r"pipeline calibrate ",
                    r"pipeline synth", r"pipeline calibration-synth",
                    r"pipeline simulate cohort", r"pipeline simulate pool", r"analysis stats",
                    r"analysis figures", r"analysis power"):
        assert not re.search(r" --force( |$)", command(pattern)), command(pattern)
    assert "--force-map" not in r.stdout  # a QA-rejected map never drives a make run
