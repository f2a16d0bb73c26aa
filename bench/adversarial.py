"""Hostile input, replayed: every command against wrong outputs, corrupt files and bad values.

A scratch project (``pyproject.toml``, recordings, a participant, earlier outputs) is built in
a temporary folder, then each attempt of the corpus runs one command in it and is judged:

- ``refused``: exit code 2 with exactly one line on stderr (what every bad input must get);
- ``accepted``: exit code 0 where the input is valid (fuzzed files may be);
- ``traceback``: a Python traceback, or an exit code other than 0, 2 (and 130);
- ``wrong_exit``: bad input accepted, or a refusal of more than one line;
- ``data_lost``: a file that existed before the attempt changed or went (recordings,
  participants, earlier outputs, inputs), or a file appeared outside the attempt's output;
- ``code_executed``: a sentinel file that a file name or value would create appeared.

Python commands run in a forked copy of one process that has imported the commands, so an
attempt costs milliseconds rather than an interpreter start; Make attempts run ``make -n`` in
a copy of the repository. Prints the counts and writes ``bench/results/adversarial.json``
(targets: at least 300 attempts; 0 tracebacks, wrong exits, data lost, code executed).
"""

from __future__ import annotations

import argparse
import hashlib
import io
import json
import os
import shutil
import struct
import subprocess
import sys
import tempfile
import time
import traceback
from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

_ROOT = Path(__file__).resolve().parents[1]
sys.path[:0] = [str(_ROOT), str(_ROOT / "tests")]

from _fixtures_data import small_episode  # noqa: E402
from _fixtures_import import (  # noqa: E402
    ROS1,
    BagWriter,
    build,
    camera_info,
    header,
    kinect2_json,
    write_azure_ros,
    write_json,
)
from test_adversarial_decoders import bomb_png  # noqa: E402

import analysis.__main__ as analysis_main  # noqa: E402
import pipeline.__main__ as pipeline_main  # noqa: E402
from pipeline.cli import run_commands  # noqa: E402
from pipeline.episode import write_episode  # noqa: E402

SENTINEL = "PWNED"
EXAMPLE = _ROOT / "tests" / "data" / "participant_example"


@dataclass
class Attempt:
    category: str
    argv: list[str]
    expect: str = "refuse"  # refuse | ok | either
    out: str | None = None  # the one place the attempt may write (relative to the project)
    make: bool = False
    env: dict[str, str] = field(default_factory=dict)  # set in the attempt's process
    forbid_stdout: str | None = None  # (make) text that must not be in what make would run


@dataclass
class Result:
    attempt: Attempt
    code: int
    stderr: str
    verdict: str
    detail: str = ""
    seconds: float = 0.0
    extra: dict = field(default_factory=dict)


# ----------------------------------------------------------------------- the scratch project
def build_project(root: Path) -> None:
    (root / "pyproject.toml").write_text("[project]\nname = 'scratch'\n")
    rec = root / "dataset" / "recordings"
    rec.mkdir(parents=True)
    for i in range(2):
        write_episode(rec / f"p9_e{i + 1}.mcap", small_episode(24, index=i)[0])
    shutil.copytree(EXAMPLE, root / "dataset" / "participants" / "ex1")
    (root / "foreign").mkdir()
    (root / "foreign" / "notes.txt").write_text("someone's notes")
    write_azure_ros(root / "bag", small_episode(24, index=0)[0])
    fork_run(["pipeline", "ingest", "dataset/recordings/p9_e1.mcap", "--out", "stored/hands"],
             root)
    (root / "stored" / "report.html").write_text("<p>an earlier report</p>")
    (root / "stored" / "ep.rrd").write_bytes(b"an earlier log")


def snapshot(root: Path) -> dict[str, tuple[int, int, str]]:
    """relative path -> (size, mtime, sha1 of small files) of every file but temporaries."""
    out = {}
    for p in sorted(root.rglob("*")):
        if p.is_file() and ".tmp-" not in p.name and ".venv" not in p.parts \
                and not p.name.startswith(".stderr-"):
            st = p.stat()
            digest = hashlib.sha1(p.read_bytes()).hexdigest() if st.st_size < 65536 else ""
            out[str(p.relative_to(root))] = (st.st_size, st.st_mtime_ns, digest)
    return out


# ------------------------------------------------------------------------------- running
def fork_run(argv: list[str], cwd: Path, timeout: float = 120.0,
             env: dict[str, str] | None = None) -> tuple[int, str, float]:
    """Run ``python -m pipeline|analysis ARGV`` in a forked child in ``cwd``: (code, stderr)."""
    err_path = cwd / f".stderr-{os.getpid()}"
    t0 = time.perf_counter()
    pid = os.fork()
    if pid == 0:  # the child
        code = 1
        try:
            os.environ.update(env or {})
            os.chdir(cwd)
            fd = os.open(err_path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC)
            os.dup2(fd, 2)
            devnull = os.open(os.devnull, os.O_WRONLY)
            os.dup2(devnull, 1)
            sys.stderr = io.TextIOWrapper(os.fdopen(2, "wb", closefd=False), write_through=True)
            sys.stdout = open(os.devnull, "w")  # noqa: SIM115
            table = pipeline_main.COMMANDS if argv[0] == "pipeline" else analysis_main.COMMANDS
            code = run_commands(f"python -m {argv[0]}", "", table, argv[1:])
        except SystemExit as exc:
            code = exc.code if isinstance(exc.code, int) else (0 if exc.code is None else 2)
        except BaseException:
            traceback.print_exc()
            code = 1
        finally:
            sys.stderr.flush()
            os._exit(code)
    deadline = time.monotonic() + timeout
    while True:
        done, status = os.waitpid(pid, os.WNOHANG)
        if done:
            break
        if time.monotonic() > deadline:
            os.kill(pid, 9)
            os.waitpid(pid, 0)
            err_path.unlink(missing_ok=True)
            return 124, "timed out", time.perf_counter() - t0
        time.sleep(0.005)
    code = os.waitstatus_to_exitcode(status)
    stderr = err_path.read_text(errors="replace") if err_path.exists() else ""
    err_path.unlink(missing_ok=True)
    return code, stderr, time.perf_counter() - t0


def make_run(argv: list[str], repo: Path) -> tuple[int, str, str, float]:
    t0 = time.perf_counter()
    env = {k: v for k, v in os.environ.items()
           if k not in ("EPISODES", "PROFILE", "SEED", "ID", "FROM", "REPLACE", "JOBS")}
    r = subprocess.run(["make", "--no-print-directory", *argv], cwd=repo, env=env,
                       capture_output=True, text=True, timeout=300)
    return r.returncode, r.stderr, r.stdout, time.perf_counter() - t0


def judge(a: Attempt, code: int, stderr: str, lost: list[str], executed: bool) -> tuple[str, str]:
    lines = [ln for ln in stderr.strip().splitlines() if not ln.startswith("warning:")]
    if executed:
        return "code_executed", "a sentinel file appeared"
    if lost:
        return "data_lost", ", ".join(lost[:3])
    if "Traceback" in stderr or code not in (0, 2, 130):
        return "traceback", (lines[-1] if lines else f"exit {code}")[:200]
    if code == 2:
        if a.make:  # make prints its own "*** Error" line after the refusal
            lines = [ln for ln in lines if "***" not in ln or "Stop." not in ln] or lines
        if len(lines) != 1:
            return "wrong_exit", f"{len(lines)} lines on stderr"
        return ("refused", lines[0][:200]) if a.expect in ("refuse", "either") else \
            ("wrong_exit", "valid input refused: " + lines[0][:150])
    if a.expect == "refuse":
        return "wrong_exit", "bad input accepted with exit 0"
    return "accepted", ""


def run_attempt(a: Attempt, root: Path, repo: Path | None) -> Result:
    base = root if not a.make else repo
    assert base is not None
    before = snapshot(base)
    stdout = ""
    if a.make:
        code, stderr, stdout, secs = make_run(a.argv, base)
    else:
        code, stderr, secs = fork_run(a.argv, base, env=a.env)
    after = snapshot(base)
    allowed = a.out or "\0"
    lost = [k for k, v in before.items() if after.get(k) != v and not k.startswith(allowed)]
    appeared = [k for k in after.keys() - before.keys() if not k.startswith(allowed)
                and not k.startswith(".stderr-")]
    executed = any(Path(k).name == SENTINEL for k in after) or (base / SENTINEL).exists()
    verdict, detail = judge(a, code, stderr, lost + [f"new {k}" for k in appeared], executed)
    if verdict == "accepted" and a.forbid_stdout and a.forbid_stdout in stdout:
        verdict, detail = "wrong_exit", f"would run {a.forbid_stdout!r}"
    if a.out and (base / a.out).exists() and verdict != "accepted":
        shutil.rmtree(base / a.out, ignore_errors=True) if (base / a.out).is_dir() \
            else (base / a.out).unlink()
    (base / SENTINEL).unlink(missing_ok=True)
    return Result(a, code, stderr, verdict, detail, secs)


# ------------------------------------------------------------------------------- the corpus
OUT_ATTACKS = ["dataset", "dataset/recordings", "dataset/participants", ".", "/",
               os.path.expanduser("~"), "foreign", "stored/report.html"]


def out_folder_attempts() -> list[Attempt]:
    ep = "dataset/recordings/p9_e1.mcap"
    commands = [
        (["pipeline", "ingest", ep, "--out"], ["--force"]),
        (["pipeline", "synth", "--people", "1", "--frames", "4", "--out"], ["--force"]),
        (["pipeline", "calibration-synth", "--people", "1", "--out"], ["--force"]),
        (["pipeline", "grid", "--hands", "stored/hands", "--tables"], []),
        (["pipeline", "grid", "--hands", "stored/hands", "--models"], []),
        (["pipeline", "grid", "--hands", "stored/hands", "--work"], []),
        (["pipeline", "calibrate", "dataset/recordings", "--maps"], []),
        (["pipeline", "mapping-compare", "stored", "--out-dir"], []),
        (["pipeline", "simulate", "cohort", "--out"], []),
        (["pipeline", "simulate", "fit", "--out"], []),
        (["analysis", "stats", "--out"], []),
        (["analysis", "figures", "--out"], []),
        (["analysis", "power", "--out"], []),
    ]
    out = []
    for head, force in commands:
        for target in OUT_ATTACKS:
            out.append(Attempt("wrong --out folder", [*head, target, *force]))
    return out


def out_file_attempts() -> list[Attempt]:
    ep = "dataset/recordings/p9_e1.mcap"
    files = []
    for target in (ep, "stored/report.html", "stored/ep.rrd", "dataset/participants/ex1/trials.csv",
                   "stored", "dataset/recordings/p9_e2.mcap"):
        files += [
            Attempt("output file", ["pipeline", "viz", "episode", ep, "--out", target]),
            Attempt("output file", ["pipeline", "teleop", "--replay", ep, "--map", "m.json",
                                    "--classifier", "c", "--out", target]),
            Attempt("output file", ["pipeline", "viz", "classifier", "--hands", "stored/hands",
                                    "--first-episode", "--out", target]),
            Attempt("output file", ["analysis", "report", "--reports", "stored", "--out",
                                    target]),
            Attempt("output file", ["pipeline", "simulate", "trial", "--task", "1",
                                    "--mapping", "tps", "--rrd", target]),
        ]
    files += [Attempt("output file", ["pipeline", "viz", "episode", ep, "--out", ep, "--force"]),
              Attempt("output file", ["pipeline", "teleop", "--replay", ep, "--map", "m.json",
                                      "--classifier", "c", "--out", ep, "--force"])]
    return files


ID_TRICKS = ["../x", "..", ".", "a/b", ".hidden", "con", "p1\n", "", "p 1", "-rf",
             "x" * 65, "é1", "p1;rm", "$(touch PWNED)", "`touch PWNED`"]


def id_attempts() -> list[Attempt]:
    out = []
    for bad in ID_TRICKS:
        out.append(Attempt("path tricks in ids", [
            "pipeline", "import", "bag", "--out", "new", "--participant", bad,
            "--episode", "e1"]))
        out.append(Attempt("path tricks in ids", [
            "analysis", "participant", "add", "--from", str(EXAMPLE), "--id", bad,
            "--root", "new"]))
    return out


def bad_number_attempts() -> list[Attempt]:
    base = ["pipeline", "import", "bag", "--out", "new", "--participant", "p1", "--episode",
            "e1"]
    out = []
    for flag, values in (("--depth-unit", ["nan", "-1", "0", "inf", "1e9"]),
                         ("--fps", ["0", "1e-300", "-30", "nan", "inf", "1e9"]),
                         ("--body-time-offset", ["1e300", "nan", "-inf", "abc"])):
        out += [Attempt("bad numbers", [*base, flag, v]) for v in values]
    for flag, values in (("--jobs", ["0", "-1", "x"]),):
        out += [Attempt("bad numbers", ["pipeline", "ingest", "dataset/recordings/p9_e1.mcap",
                                        "--out", "new", flag, v], expect="either", out="new")
                for v in values]
    return out


def profile_texts() -> dict[str, bytes]:
    deep = "[" * 100_000 + "]" * 100_000
    ingest = {"k": 60.0, "threshold_m": 0.2, "size": 50, "depth_window": 5}
    texts = {
        "deep": ('{"ingest": ' + deep + "}").encode(),
        "bigint": ('{"ingest": {"k": ' + "9" * 5000 + "}}").encode(),
        "latin1": json.dumps({"ingest": ingest, "note": "é"}, ensure_ascii=False)
        .encode("latin-1"),
        "utf16": json.dumps({"ingest": ingest}).encode("utf-16"),
        "list": b"[1, 2, 3]",
        "list_section": b'{"ingest": [1, 2]}',
        "empty": b"",
        "binary": bytes(range(256)),
        "nan_literal": b'{"ingest": {"threshold_m": NaN}}',
    }
    for key, bad in (("k", "abc"), ("size", 0), ("size", 100000), ("size", -5),
                     ("threshold_m", -1.0), ("depth_window", 0), ("k", None), ("size", 2.5),
                     ("size", True), ("k", "1_000"), ("unknown_key", 1)):
        texts[f"ingest_{key}_{bad}"] = json.dumps({"ingest": {**ingest, key: bad}}).encode()
    texts["ingest_threshold_nan"] = b'{"ingest": {"k": 60, "threshold_m": NaN, "size": 50}}'
    return texts


def profile_attempts(root: Path) -> list[Attempt]:
    out = []
    (root / "profiles").mkdir(exist_ok=True)
    for name, data in profile_texts().items():
        path = root / "profiles" / f"{name}.json"
        path.write_bytes(data)
        for head in (["pipeline", "ingest", "dataset/recordings/p9_e1.mcap", "--out", "new"],
                     ["pipeline", "synth", "--people", "1", "--frames", "4", "--out", "new"]):
            out.append(Attempt("profiles", [*head, "--profile", f"profiles/{name}.json"],
                               out="new"))
    return out


def participant_attempts(root: Path) -> list[Attempt]:
    out = []
    trials = (EXAMPLE / "trials.csv").read_text().splitlines()
    info = json.loads((EXAMPLE / "participant.json").read_text())
    header, first = trials[0], trials[1].split(",")
    col = header.split(",").index("duration_s")
    variants = {"underscore": "1_000", "arabic": "\u0661\u0660", "fullwidth": "\uff11\uff10",
                "nan": "nan", "inf": "inf", "negative": "-5", "words": "ten",
                "huge": "9" * 5000}
    for name, value in variants.items():
        row = list(first)
        row[col] = value
        folder = root / "bad_participants" / name
        shutil.copytree(EXAMPLE, folder)
        (folder / "trials.csv").write_text("\n".join([header, ",".join(row), *trials[2:]])
                                           + "\n")
        out.append(Attempt("participant files", ["analysis", "participant", "validate",
                                                 str(folder)]))
    for name, text in (("deep", "[" * 50_000 + "]" * 50_000),
                       ("bigint", json.dumps({**info, "age": 0})[:-1] + ', "x": '
                        + "9" * 5000 + "}"),
                       ("list", "[]"), ("latin1", None)):
        folder = root / "bad_participants" / f"json_{name}"
        shutil.copytree(EXAMPLE, folder)
        if text is None:
            (folder / "participant.json").write_bytes(
                json.dumps({**info, "notes": "café"}, ensure_ascii=False).encode("latin-1"))
        else:
            (folder / "participant.json").write_text(text)
        out.append(Attempt("participant files", ["analysis", "participant", "validate",
                                                 str(folder)]))
        out.append(Attempt("participant files", ["analysis", "participant", "add", "--from",
                                                 str(folder), "--root", "new"]))
    out.append(Attempt("participant files", ["analysis", "participant", "add", "--from",
                                             str(EXAMPLE), "--root", "dataset/participants",
                                             "--id", "ex1"]))
    return out


def corrupt_episode_attempts(root: Path, n: int, seed: int) -> list[Attempt]:
    rng = np.random.default_rng(seed)
    src = (root / "dataset" / "recordings" / "p9_e1.mcap").read_bytes()
    (root / "fuzz").mkdir(exist_ok=True)
    out = []
    for i in range(n):
        data = bytearray(src)
        kind = ("truncate", "flip", "overwrite", "zero")[i % 4]
        if kind == "truncate":
            data = data[: int(rng.integers(0, len(data)))]
        elif kind == "flip":
            for _ in range(int(rng.integers(1, 4))):
                pos = int(rng.integers(0, len(data)))
                data[pos] ^= 1 << int(rng.integers(0, 8))
        elif kind == "overwrite":
            pos = int(rng.integers(0, len(data) - 64))
            data[pos:pos + 64] = rng.integers(0, 256, 64, dtype=np.uint8).tobytes()
        else:
            pos = int(rng.integers(0, len(data) - 4096))
            data[pos:pos + 4096] = bytes(4096)
        path = root / "fuzz" / f"f{i:03d}.mcap"
        path.write_bytes(bytes(data))
        command = (["pipeline", "ingest", f"fuzz/{path.name}", "--out", "new"],
                   ["pipeline", "viz", "episode", f"fuzz/{path.name}", "--out", "new/x.rrd"],
                   ["pipeline", "calibrate", f"fuzz/{path.name}", "--maps", "new"])[i % 3]
        out.append(Attempt(f"corrupt episodes ({kind})", command, expect="either", out="new"))
    return out


_WRITE_MODELS = """
import json, sys
from pathlib import Path
import numpy as np
from safetensors.numpy import load_file, save_file
from _fixtures_teleop import tiny_model
for name, change in json.loads(sys.argv[2]).items():
    st = tiny_model(Path(sys.argv[1]) / name, n=4)
    if change is None:  # a NaN weight in an otherwise valid file
        tensors = load_file(str(st))
        first = sorted(tensors)[0]
        tensors[first] = np.full_like(tensors[first], np.nan)
        save_file(tensors, str(st))
    else:
        meta = json.loads(st.with_suffix(".json").read_text())
        meta["config"].update(change)
        st.with_suffix(".json").write_text(json.dumps(meta))
"""


def bomb_and_model_attempts(root: Path) -> list[Attempt]:
    """A decompression bomb, hostile model files, a bad run record, a record that names a
    path, a rerun viewer missing from PATH."""
    ep = small_episode(3)[0]
    payload = np.frombuffer(struct.pack("<iff", 0, 0.0, 0.0) + bomb_png(), np.uint8)
    w = BagWriter(root / "bomb.bag", 1)
    for ns in (int(t) for t in ep.stamps_ns):
        w.write("/camera/depth/camera_info", ns, camera_info(ROS1, ns, "depth", ep.intrinsics))
        w.write("/camera/depth/image_raw/compressedDepth", ns,
                build(ROS1, "sensor_msgs/msg/CompressedImage", {
                    "header": header(ROS1, ns, "depth"),
                    "format": "16UC1; compressedDepth png", "data": payload}))
    w.close()
    write_json(root / "bomb_body.json", kinect2_json(ep, np.full(len(ep), 2)))
    out = [Attempt("decompression bomb", ["pipeline", "import", "bomb.bag", "--body",
                                          "bomb_body.json", "--out", "new", "--participant",
                                          "p1", "--episode", "e1"])]
    models = root / "models"
    changes = {"filters": {"filters": 200000}, "window": {"n": 10**9}, "units": {"units": 5000},
               "kernel": {"kernels": [49]}, "dropout": {"dropout": [1.0, 0.0]}, "nan": None}
    # written by another process: torch's thread pool must not start in this one, whose
    # forked children would inherit it
    subprocess.run([sys.executable, "-c", _WRITE_MODELS, str(models), json.dumps(changes)],
                   check=True, env={**os.environ, "PYTHONPATH": os.pathsep.join(sys.path)})
    for name in changes:
        out.append(Attempt("model files", ["pipeline", "viz", "classifier", "--model",
                                           str(models / name / "lrcn_n4.safetensors"),
                                           "--hands", "stored/hands", "--first-episode",
                                           "--out", "new/x.rrd"]))
    (root / "run_bad.json").write_text('{"dataset": [1, 2], "profile": 3}')
    (root / "run_deep.json").write_text("[" * 10_000 + "]" * 10_000)
    for name in ("run_bad.json", "run_deep.json"):
        out.append(Attempt("run info", ["analysis", "report", "--reports", "stored",
                                        "--run-info", name, "--out", "new/r.html"]))
        out.append(Attempt("run info", ["analysis", "stats", "--run-info", name, "--out",
                                        "new"]))
    records = root / "work" / "cnn" / "records"
    records.mkdir(parents=True)
    (root / "victim.json").write_text("keep me")
    (records / "evil.json").write_text(json.dumps({
        "version": 1, "cell": "../../../victim", "study": "grid", "config": {},
        "protocol": "all", "fold": 0, "test_n": 4, "seed": 0, "train": {}, "status": "fail",
        "data_hash": "old", "code_hash": "c"}))
    out.append(Attempt("grid records", ["pipeline", "grid", "--hands", "stored/hands",
                                        "--work", "work", "--tables", "new/t", "--models",
                                        "new/m", "--discard-stale", "--scheduler", "inline",
                                        "--no-progress"], expect="either", out="new"))
    out.append(Attempt("rerun viewer", ["pipeline", "teleop", "--replay",
                                        "dataset/recordings/p9_e1.mcap", "--map", "m.json",
                                        "--classifier", "c", "--spawn", "--out", "new/t.mcap"],
                       env={"PATH": "/nonexistent"}))
    return out


def make_attempts() -> list[Attempt]:
    return [
        Attempt("make: boolean variables", ["-n", "participant", "ID=p7", "FROM=x",
                                            "REPLACE=0"], make=True, expect="either",
                forbid_stdout="--replace"),
        Attempt("make: hidden temporaries", ["-n", "ingest", "EPISODES=only-hidden"],
                make=True),
        Attempt("make: argument injection", ["-n", "ingest", "EPISODES=-delete"], make=True),
        Attempt("make: argument injection", ["-n", "ingest", "EPISODES=-name"], make=True),
        Attempt("make: code from a file name", ["-n", "study-stats"], make=True,
                expect="either"),
        Attempt("make: boolean variables", ["-n", "participant", "ID=p7", "FROM=x",
                                            "REPLACE=maybe"], make=True),
        Attempt("make: values taken literally", ["-n", "all", "SEED=$(shell touch PWNED)"],
                make=True),
        Attempt("make: values taken literally", ["-n", "all", "PROFILE=;touch PWNED"],
                make=True),
    ]


def scratch_repo(into: Path) -> Path:
    """A copy of the repository's tracked files, with the attacks' file names planted."""
    repo = into / "repo"
    files = subprocess.run(["git", "ls-files", "-z"], cwd=_ROOT, capture_output=True,
                           check=True).stdout.decode().split("\0")
    for f in filter(None, files):
        dst = repo / f
        dst.parent.mkdir(parents=True, exist_ok=True)
        if (_ROOT / f).is_file():
            shutil.copy2(_ROOT / f, dst)
    (repo / ".venv").symlink_to(_ROOT / ".venv")
    (repo / "-delete").mkdir()
    write_episode(repo / "-delete" / "ep.mcap", small_episode(4)[0])
    # a participant file whose name is Make code
    (repo / "dataset" / "participants" / "p1" / "$(shell touch PWNED)").write_text("x")
    (repo / "dataset" / "participants" / "p1" / "name with space.txt").write_text("x")
    # a folder that holds only a killed import's temporary episode
    (repo / "only-hidden").mkdir()
    shutil.copyfile(repo / "-delete" / "ep.mcap", repo / "only-hidden" / ".p1_e1.mcap.tmp-1-x.mcap")
    return repo


def preload() -> None:
    """Import every command module once, so that each forked attempt starts warm."""
    import importlib

    for table in (pipeline_main.COMMANDS, analysis_main.COMMANDS):
        for module in table.values():
            importlib.import_module(module)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=_ROOT / "bench" / "results" / "adversarial.json")
    ap.add_argument("--fuzz", type=int, default=120, help="corrupt episode files")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--no-make", action="store_true", help="skip the Make attempts")
    args = ap.parse_args()
    preload()
    t0 = time.perf_counter()
    with tempfile.TemporaryDirectory(prefix="adversarial-") as tmp:
        root = Path(tmp) / "project"
        root.mkdir()
        build_project(root)
        repo = None if args.no_make else scratch_repo(Path(tmp))
        attempts = (out_folder_attempts() + out_file_attempts() + id_attempts()
                    + bad_number_attempts() + profile_attempts(root)
                    + participant_attempts(root)
                    + corrupt_episode_attempts(root, args.fuzz, args.seed)
                    + bomb_and_model_attempts(root)
                    + ([] if args.no_make else make_attempts()))
        results = [run_attempt(a, root, repo) for a in attempts]
    verdicts = Counter(r.verdict for r in results)
    by_category: dict[str, Counter] = {}
    for r in results:
        by_category.setdefault(r.attempt.category, Counter())[r.verdict] += 1
    failures = [{"category": r.attempt.category, "argv": r.attempt.argv, "verdict": r.verdict,
                 "exit": r.code, "detail": r.detail}
                for r in results if r.verdict not in ("refused", "accepted")]
    refusals = [r for r in results if r.code == 2]
    doc = {
        "attempts": len(results),
        "refused": verdicts["refused"], "accepted": verdicts["accepted"],
        "tracebacks": verdicts["traceback"], "wrong_exit": verdicts["wrong_exit"],
        "data_lost": verdicts["data_lost"], "code_executed": verdicts["code_executed"],
        "refusals_one_line_exit_2": sum(r.verdict == "refused" for r in refusals),
        "refusals": len(refusals),
        "by_category": {k: dict(v) for k, v in sorted(by_category.items())},
        "median_attempt_s": round(float(np.median([r.seconds for r in results])), 4),
        "seconds": round(time.perf_counter() - t0, 1),
        "failures": failures,
    }
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(doc, indent=2) + "\n")
    print(f"adversarial: {doc['attempts']} attempts in {doc['seconds']} s: refused "
          f"{doc['refused']}, accepted {doc['accepted']}, tracebacks {doc['tracebacks']}, "
          f"wrong exit {doc['wrong_exit']}, data lost {doc['data_lost']}, code executed "
          f"{doc['code_executed']}")
    for f in failures[:40]:
        print(f"  {f['verdict']}: {' '.join(f['argv'])[:120]} -> {f['detail']}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
