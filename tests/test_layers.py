"""The import graph keeps its layers: study < pipeline < analysis, no cycle between the
top-level packages, and the lower layers of pipeline (mapping, robot, classifier models,
synthetic data) and the study contract never import the viz package or the MCAP stack,
except the modules that read or write episodes."""

from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("study", "pipeline", "analysis")  # lowest first: each may import only those before
LOWER = ("study", "pipeline.mapping", "pipeline.robot", "pipeline.synth",
         "pipeline.classify.models")
VIZ = ("pipeline.viz", "rerun")
MCAP = ("mcap", "mcap_ros2", "rosbags", "pipeline.episode", "pipeline.rosmsg")
#: lower-layer modules that do episode I/O, and why
EPISODE_IO = {
    "pipeline.mapping.session": "reads calibration sessions (import inside read_session)",
    "pipeline.mapping.calibsynth": "writes synthetic calibration sessions",
    "pipeline.synth.episodes": "writes synthetic episodes",
    "pipeline.synth.cli": "the synth command, writes episodes",
}


def _modules() -> dict[str, set[str]]:
    """module name -> every absolute module it imports (top level or inside functions)."""
    out: dict[str, set[str]] = {}
    for pkg in PACKAGES:
        for path in sorted((ROOT / pkg).rglob("*.py")):
            parts = path.relative_to(ROOT).with_suffix("").parts
            name = ".".join(parts[:-1] if parts[-1] == "__init__" else parts)
            imports: set[str] = set()
            for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
                if isinstance(node, ast.Import):
                    imports.update(a.name for a in node.names)
                elif isinstance(node, ast.ImportFrom):
                    if node.level:  # relative: resolve against this module's package
                        base = parts[:-1] if parts[-1] != "__init__" else parts[:-1]
                        base = base[: len(base) - node.level + 1]
                        mod = ".".join(base + ((node.module,) if node.module else ()))
                    else:
                        mod = node.module or ""
                    imports.add(mod)
                    imports.update(f"{mod}.{a.name}" for a in node.names)
            out[name] = imports
    return out


MODULES = _modules()


def _under(name: str, prefixes: tuple[str, ...]) -> bool:
    return any(name == p or name.startswith(p + ".") for p in prefixes)


def test_the_walk_sees_the_packages():
    assert {"study.ids", "pipeline.mapping.tps", "analysis.stats"} <= set(MODULES)
    assert "pipeline.episode" in MODULES["pipeline.mapping.calibsynth"]


def test_no_cycle_between_top_level_packages():
    edges = {(m.split(".")[0], i.split(".")[0]) for m, imps in MODULES.items() for i in imps}
    edges = {(a, b) for a, b in edges if a != b and b in PACKAGES}
    upward = sorted((a, b) for a, b in edges if PACKAGES.index(b) > PACKAGES.index(a))
    assert not upward, f"a lower package imports a higher one: {upward}"
    offenders = {m: sorted(i for i in imps if _under(i, ("analysis",)))
                 for m, imps in MODULES.items() if _under(m, ("pipeline", "study"))}
    assert not {m: v for m, v in offenders.items() if v}


def test_lower_layers_import_neither_viz_nor_mcap():
    bad = {}
    for m, imps in MODULES.items():
        if not _under(m, LOWER):
            continue
        forbidden = VIZ if m in EPISODE_IO else VIZ + MCAP
        hits = sorted(i for i in imps if _under(i, forbidden))
        if hits:
            bad[m] = hits
    assert not bad, f"lower-layer modules importing viz / MCAP: {bad}"


@pytest.mark.parametrize("module", ["study", "study.folders", "pipeline.mapping",
                                    "pipeline.mapping.tps", "pipeline.mapping.calibrate",
                                    "pipeline.robot", "pipeline.classify.models",
                                    "pipeline.synth.body", "pipeline.synth.render"])
def test_importing_a_lower_layer_loads_no_viz_and_no_mcap(module):
    code = (f"import sys, {module}\n"
            f"heavy = {VIZ + MCAP!r}\n"
            "print(sorted(k for k in sys.modules if any(k == h or k.startswith(h + '.') "
            "for h in heavy)))")
    r = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True,
                       timeout=60, check=True)
    assert r.stdout.strip() == "[]", f"import {module} loads {r.stdout.strip()}"
