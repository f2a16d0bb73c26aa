"""The study report: one self-contained HTML page gathering every stage's records.

``python -m analysis report`` reads ``reports/`` (this area's stats and figures, the
classifier, mapping and simulation stages' records) and the run record that Make writes
(``--run-info``: which dataset and profile made the results), and renders
``analysis/templates/study_report.html.j2`` to ``reports/study_report.html``. The sections
(``analysis.report_sections``) read declared fields of declared records and hand them to the
rendering primitives (``analysis.render``); nothing is computed here. A record that does not
exist yet is shown as "missing (run make X)".
"""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any, Final

from jinja2 import Environment, FileSystemLoader, StrictUndefined

from analysis.report_sections import Inputs, build_sections
from analysis.stats import load_reference, read_run_info
from pipeline.cli import add_force_argument
from study import outputs
from study.atomic import atomic_path

TEMPLATES: Final[Path] = Path(__file__).with_name("templates")


def build(reports: Path, run_info: Path | None = None) -> dict[str, Any]:
    """Template context: every section, in order."""
    if run_info is not None:
        read_run_info(run_info)  # a bad --run-info is one line, not a report without it
    inp = Inputs(reports, run_info)
    sections = build_sections(inp)
    inputs = (inp.config or {}).get("inputs", {})
    return {"title": "User study report", "paper": load_reference()["paper"],
            "sections": sections, "inputs": inputs,
            "n_missing": sum(s.n_missing for s in sections)}


def render(context: dict[str, Any]) -> str:
    env = Environment(loader=FileSystemLoader(TEMPLATES), autoescape=True,
                      undefined=StrictUndefined, trim_blocks=True, lstrip_blocks=True)
    return env.get_template("study_report.html.j2").render(**context)


def write_report(reports: Path, out: Path, run_info: Path | None = None) -> dict[str, Any]:
    context = build(reports, run_info)
    page = render(context)
    with atomic_path(out, suffix=".html") as tmp:
        tmp.write_text(page, encoding="utf-8")
    return context


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--reports", type=Path, default=Path("reports"),
                        help="folder holding every stage's artifacts (default reports)")
    parser.add_argument("--out", type=Path, default=None,
                        help="HTML file to write (default REPORTS/study_report.html)")
    parser.add_argument("--run-info", type=Path, default=None,
                        help="run.json written by Make: the dataset and profile of this run")
    add_force_argument(parser, "replace the HTML file if it exists")


def run(args: argparse.Namespace) -> int:
    out = args.out or args.reports / "study_report.html"
    outputs.claim_file(out, "analysis report", force=args.force,
                       inputs=[p for p in (args.run_info,) if p])
    ctx = write_report(args.reports, out, args.run_info)
    print(f"wrote {out} ({len(ctx['sections'])} sections, {ctx['n_missing']} missing "
          "artifacts)")
    return 0
