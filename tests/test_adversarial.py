"""Outputs never destroy what a command did not create, and killed writers lose nothing.

Each test is a reproduction of an attack or accident on the commands' outputs: a wrong
``--out``, an output equal to an input, an existing file, and ``kill -9`` at every rename of
a write. The property is the same throughout: a refusal is one line on stderr with exit code
2, and every file that existed before is byte-for-byte what it was.
"""

from __future__ import annotations

import hashlib
import os
import shutil
import signal
import subprocess
import sys
from pathlib import Path

import pytest
from _fixtures_classifier import make_hands, tiny_profile
from _fixtures_data import small_episode
from _fixtures_import import write_azure_ros

from pipeline.episode import write_episode
from study import outputs
from study.atomic import atomic_dir, atomic_path, remove_stale_temporaries

REPO = Path(__file__).resolve().parents[1]
EXAMPLE = REPO / "tests" / "data" / "participant_example"
ENV = {**os.environ, "PYTHONPATH": str(REPO)}

# Runs ``python -m MODULE ARGS`` and SIGKILLs the process at its KILL_AT-th rename (os.replace
# or the exchanging rename of study.atomic), the moment an atomic write commits.
KILL_AT_RENAME = """
import os, runpy, signal, sys
import study.atomic as atomic
n, calls, real_replace, real_exchange = int(os.environ["KILL_AT"]), [0], os.replace, \\
    atomic._exchange
def counted(real):
    def call(*a, **k):
        calls[0] += 1
        if calls[0] >= n:
            os.kill(os.getpid(), signal.SIGKILL)
        return real(*a, **k)
    return call
os.replace, atomic._exchange = counted(real_replace), counted(real_exchange)
module = sys.argv[1]
sys.argv = [module, *sys.argv[2:]]
runpy.run_module(module, run_name="__main__", alter_sys=True)
"""


def run(*args: str, cwd: Path = REPO, kill_at: int | None = None,
        timeout: float = 300) -> subprocess.CompletedProcess:
    cmd = [sys.executable, "-m", *args] if kill_at is None else \
        [sys.executable, "-c", KILL_AT_RENAME, *args]
    env = ENV if kill_at is None else {**ENV, "KILL_AT": str(kill_at)}
    return subprocess.run(cmd, cwd=cwd, env=env, capture_output=True, text=True,
                          timeout=timeout)


def refused(r: subprocess.CompletedProcess, *needles: str) -> str:
    assert r.returncode == 2, r.stdout + r.stderr
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in r.stderr, r.stderr
    for n in needles:
        assert n in lines[0], lines[0]
    return lines[0]


def is_temporary(path: Path) -> bool:
    return any(".tmp-" in part or ".old-" in part for part in path.parts)


def snapshot(root: Path) -> dict[str, str]:
    """relative path -> sha256 of every file under ``root`` (hidden ones included), but for
    the temporaries of writers (which a kill leaves, and the next write removes)."""
    return {str(p.relative_to(root)): hashlib.sha256(p.read_bytes()).hexdigest()
            for p in sorted(root.rglob("*")) if p.is_file() and not is_temporary(p)}


def temporaries(root: Path) -> list[str]:
    return sorted(str(p.relative_to(root)) for p in root.rglob("*") if is_temporary(p))


@pytest.fixture(scope="module")
def project(tmp_path_factory) -> Path:
    """A scratch checkout layout: recordings, participants, a pyproject.toml."""
    root = tmp_path_factory.mktemp("project")
    (root / "pyproject.toml").write_text("[project]\nname = 'scratch'\n")
    rec = root / "dataset" / "recordings"
    rec.mkdir(parents=True)
    write_episode(rec / "p9_e1.mcap", small_episode(20, index=0)[0])
    write_episode(rec / "p9_e2.mcap", small_episode(20, index=1)[0])
    shutil.copytree(EXAMPLE, root / "dataset" / "participants" / "p1")
    return root


# ------------------------------------------------------------------ wrong --out, wrong files
@pytest.mark.parametrize("out", ["dataset/recordings", "dataset", ".", "dataset/participants"])
def test_ingest_never_replaces_a_data_root(project, out):
    before = snapshot(project)
    refused(run("pipeline", "ingest", "dataset/recordings/p9_e1.mcap", "--out", out,
                "--force", cwd=project), "--out")
    assert snapshot(project) == before


def test_cohort_out_dataset_keeps_the_participants(project):
    before = snapshot(project)
    refused(run("pipeline", "simulate", "cohort", "--out", "dataset", cwd=project),
            "never a command's output")
    assert snapshot(project) == before


def test_folder_of_foreign_files_refused_marked_folder_reused(project, tmp_path):
    ep = str(project / "dataset" / "recordings" / "p9_e1.mcap")
    mine = tmp_path / "mine"
    mine.mkdir()
    (mine / "notes.txt").write_text("my notes")
    refused(run("pipeline", "ingest", ep, "--out", str(mine)), "did not write", "notes.txt")
    refused(run("pipeline", "ingest", ep, "--out", str(mine), "--force"), "notes.txt")
    assert [p.name for p in mine.iterdir()] == ["notes.txt"]
    hands = tmp_path / "hands"
    for _ in range(2):  # a new folder, then the folder this command marked
        assert run("pipeline", "ingest", ep, "--out", str(hands)).returncode == 0
    assert outputs.read_marker(hands) == {"pipeline ingest"}
    # an unmarked copy of a hand dataset: --force takes it over, nothing else does
    copy = tmp_path / "copy"
    shutil.copytree(hands, copy)
    (copy / outputs.MARKER).unlink()
    refused(run("pipeline", "ingest", ep, "--out", str(copy)), "--force")
    assert run("pipeline", "ingest", ep, "--out", str(copy), "--force").returncode == 0


def test_output_equal_to_an_input_is_refused(project, tmp_path):
    ep = tmp_path / "x.mcap"
    shutil.copyfile(project / "dataset" / "recordings" / "p9_e1.mcap", ep)
    before = ep.read_bytes()
    line = refused(run("pipeline", "teleop", "--replay", str(ep), "--out", str(ep), "--map",
                       str(tmp_path / "m.json"), "--classifier", str(tmp_path / "c"),
                       "--force"), "input")
    assert str(ep) in line
    refused(run("pipeline", "viz", "episode", str(ep), "--out", str(ep), "--force"), "input")
    refused(run("pipeline", "ingest", str(ep), "--out", str(tmp_path)), "input")
    assert ep.read_bytes() == before


def test_an_existing_output_file_needs_force(project, tmp_path):
    ep = str(project / "dataset" / "recordings" / "p9_e1.mcap")
    rrd = tmp_path / "ep.rrd"
    rrd.write_bytes(b"someone's log")
    refused(run("pipeline", "viz", "episode", ep, "--out", str(rrd)), "exists", "--force")
    assert rrd.read_bytes() == b"someone's log"
    assert run("pipeline", "viz", "episode", ep, "--out", str(rrd), "--force").returncode == 0
    assert rrd.read_bytes() != b"someone's log"


def test_atomic_writes_refuse_to_replace_a_claimed_input(tmp_path):
    out = tmp_path / "out"
    out.mkdir()
    (tmp_path / "in.json").write_text("{}")
    outputs.claim_dir(out, "test", inputs=[tmp_path / "in.json"])
    try:
        with pytest.raises(outputs.UserError, match="is an input"), \
                atomic_path(tmp_path / "in.json"):
            pass
    finally:
        outputs._inputs.clear()
        outputs._claimed.clear()
    assert (tmp_path / "in.json").read_text() == "{}"


# --------------------------------------------------------------- leftovers of killed writers
def _dead_pid() -> int:
    p = subprocess.Popen([sys.executable, "-c", "pass"])
    p.wait()
    return p.pid


def test_a_killed_writers_temporaries_go_at_the_next_write(tmp_path):
    target = tmp_path / "ep.mcap"
    dead, alive = _dead_pid(), os.getpid()
    (tmp_path / f".ep.mcap.tmp-{dead}-abc.mcap").write_bytes(b"partial")
    (tmp_path / f".ep.mcap.tmp-{alive}-def.mcap").write_bytes(b"being written")
    with atomic_path(target, suffix=".mcap") as tmp:
        tmp.write_bytes(b"complete")
    assert sorted(p.name for p in tmp_path.iterdir()) == [
        f".ep.mcap.tmp-{alive}-def.mcap", "ep.mcap"]


def test_a_folder_a_kill_left_aside_comes_back(tmp_path):
    target = tmp_path / "hands"
    aside = tmp_path / f".hands.old-{_dead_pid()}"
    aside.mkdir()
    (aside / "info.json").write_text("the previous dataset")
    assert remove_stale_temporaries(target) == [aside.name]
    assert (target / "info.json").read_text() == "the previous dataset"
    with atomic_dir(target) as tmp:
        (tmp / "info.json").write_text("new")
    assert [p.name for p in tmp_path.iterdir()] == ["hands"]


def _kill_points(args: list[str], out_root: Path, stored: Path, points: range,
                 cwd: Path = REPO) -> None:
    """Kill ``args`` at each rename of ``points``: ``stored`` keeps its bytes (or is the new
    complete output), and the next full run leaves no temporary behind."""
    before, killed = snapshot(stored), 0
    for k in points:
        r = run(*args, kill_at=k, cwd=cwd)
        if r.returncode != -signal.SIGKILL:  # fewer renames than k: the run completed
            assert r.returncode == 0, (k, r.stderr)
            break
        killed += 1
        assert snapshot(stored) == before, f"kill at rename {k} changed {stored}"
    assert killed, "no run was killed"
    r = run(*args, cwd=cwd)
    assert r.returncode == 0, r.stderr
    assert temporaries(out_root) == []


def test_kill_9_ingest(project, tmp_path):
    eps = [str(p) for p in sorted((project / "dataset" / "recordings").glob("*.mcap"))]
    hands = tmp_path / "hands"
    assert run("pipeline", "ingest", eps[0], "--out", str(hands)).returncode == 0
    _kill_points(["pipeline", "ingest", *eps, "--out", str(hands)], tmp_path, hands,
                 range(1, 4))


def test_kill_9_import(tmp_path):
    ep, _ = small_episode(40)
    bag = write_azure_ros(tmp_path / "bag", ep)
    out = tmp_path / "recordings"
    args = ["pipeline", "import", str(bag), "--out", str(out), "--participant", "p1",
            "--episode", "e1"]
    assert run(*args).returncode == 0
    _kill_points([*args, "--force"], tmp_path, out, range(1, 3))


def test_kill_9_participant_add(tmp_path):
    root = tmp_path / "participants"
    args = ["analysis", "participant", "add", "--from", str(EXAMPLE), "--id", "ex1",
            "--root", str(root)]
    assert run(*args).returncode == 0
    _kill_points([*args, "--replace"], tmp_path, root, range(1, 3))


def test_kill_9_grid(tmp_path):
    hands = make_hands(tmp_path / "hands", people=2, episodes=2, frames=40)
    prof = tiny_profile(tmp_path / "tiny.json", protocols=["episode"])
    args = ["pipeline", "grid", "--profile", str(prof), "--hands", str(hands), "--scheduler",
            "inline", "--no-progress", "--work", str(tmp_path / "work"),
            "--tables", str(tmp_path / "tables"), "--models", str(tmp_path / "models"),
            "--paper-exact"]
    assert run(*args).returncode == 0, "the first grid run"
    _kill_points(args, tmp_path, tmp_path / "tables", range(1, 2))
