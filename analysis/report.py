"""The study report: one self-contained HTML page gathering every stage's artifacts.

``python -m analysis report`` reads ``reports/`` (this area's stats and figures and the
classifier, mapping and simulation stages' tables) and renders
``analysis/templates/study_report.html.j2`` to ``reports/study_report.html``. Every number
comes from an artifact; an artifact that does not exist yet is shown as "missing (run make
X)". CSV and JSON artifacts of other stages are rendered generically, whatever their columns.
"""

from __future__ import annotations

import argparse
import base64
import html
import json
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Final

import pandas as pd
from jinja2 import Environment, FileSystemLoader, StrictUndefined

from analysis import schema
from analysis.stats import load_reference
from analysis.tables import paper_layout
from pipeline.atomic import atomic_path

TEMPLATES: Final[Path] = Path(__file__).with_name("templates")
MAX_ROWS: Final[int] = 200  # longest artifact table shown in full


@dataclass(frozen=True)
class Artifact:
    """A file of another stage that the report shows, and how to produce it."""

    rel: str  # path under the reports folder
    title: str
    make: str  # make target that produces it

    def hint(self) -> str:
        return f"missing (run make {self.make})"


def _ext(rel: str, title: str) -> Artifact:
    # Other stages' artifacts are file targets of their mk files: `make reports/...`.
    return Artifact(rel, title, f"reports/{rel}")


CLASSIFIER: Final[tuple[Artifact, ...]] = (
    _ext("tables/cnn_top10.csv", "Top-10 CNN configurations (paper Table 1)"),
    _ext("tables/lrcn_top10.csv", "Top-10 LRCN configurations (paper Table 2)"),
    _ext("tables/lrcn_seqlen.csv", "Best LRCN by sequence length (paper Table 3)"),
    _ext("tables/classifier_summary.json", "Classifier summary"),
)
MAPPING: Final[tuple[Artifact, ...]] = (
    _ext("mapping/qa.csv", "Calibration QA verdicts"),
    _ext("mapping/napm_vs_tps.csv", "NA-PM vs TPS-PM (table)"),
    _ext("mapping/napm_vs_tps.json", "NA-PM vs TPS-PM (summary)"),
    _ext("figures/napm_vs_tps.png", "NA-PM vs TPS-PM (figure)"),
)
SIMULATION: Final[tuple[Artifact, ...]] = (
    _ext("simulation/power.csv", "Simulation-based power (table)"),
    _ext("simulation/power.json", "Simulation-based power (summary)"),
    _ext("simulation/summary.json", "Simulated cohort: TPS-PM minus NA-PM per task"),
)
STATS_MAKE: Final[str] = "study-stats"
FIGURES_MAKE: Final[str] = "study-figures"
SIM_MAKE: Final[str] = "all"  # the simulation stage writes dataset/derived/simulated/


# --------------------------------------------------------------------------- blocks

@dataclass
class Block:
    """One item of a section: kind is table, figure, text or missing."""

    kind: str
    title: str = ""
    html: str = ""  # table or text HTML (already escaped)
    png_b64: str = ""
    caption: str = ""


@dataclass
class Section:
    id: str
    title: str
    intro: str = ""
    blocks: list[Block] = field(default_factory=list)

    @property
    def n_missing(self) -> int:
        return sum(b.kind == "missing" for b in self.blocks)


def fmt(x: Any, nd: int = 3) -> str:
    """A number for display: None/NaN as 'n/a', floats to ``nd`` significant decimals."""
    if x is None:
        return "n/a"
    if isinstance(x, bool):
        return "yes" if x else "no"
    if isinstance(x, int):
        return str(x)
    if isinstance(x, float):
        if not math.isfinite(x):
            return "n/a"
        if x != 0 and (abs(x) < 10 ** -nd or abs(x) >= 1e6):
            return f"{x:.{nd}g}"
        return f"{x:.{nd}f}"
    return str(x)


def table(df: pd.DataFrame, title: str = "", caption: str = "", index: bool = False) -> Block:
    """A DataFrame as an escaped HTML table block (floats to 4 decimals)."""
    shown = df.head(MAX_ROWS)
    body = shown.to_html(index=index, escape=True, border=0, classes="data", na_rep="",
                         float_format=lambda v: fmt(v, 4))
    if len(df) > MAX_ROWS:
        caption = f"{caption} (first {MAX_ROWS} of {len(df)} rows)".strip()
    return Block("table", title, body, caption=caption)


def text(content: str, title: str = "", raw_html: bool = False) -> Block:
    return Block("text", title, content if raw_html else f"<p>{html.escape(content)}</p>")


def missing(title: str, hint: str) -> Block:
    return Block("missing", title, caption=hint)


def figure(path: Path, title: str, caption: str) -> Block:
    return Block("figure", title, png_b64=base64.b64encode(path.read_bytes()).decode("ascii"),
                 caption=caption)


def _flatten(obj: Any, prefix: str = "") -> tuple[list[tuple[str, Any]], list[tuple[str, list]]]:
    """Scalars of a JSON object as (dotted key, value); lists of records kept apart."""
    scalars: list[tuple[str, Any]] = []
    records: list[tuple[str, list]] = []
    if isinstance(obj, dict):
        for k, v in obj.items():
            key = f"{prefix}.{k}" if prefix else str(k)
            if isinstance(v, list) and v and all(isinstance(r, dict) for r in v):
                records.append((key, v))
            elif isinstance(v, dict | list) and v and not _scalar_list(v):
                s, r = _flatten(v, key)
                scalars += s
                records += r
            else:
                scalars.append((key, ", ".join(fmt(x) for x in v) if isinstance(v, list)
                                else v))
    elif isinstance(obj, list):
        if obj and all(isinstance(r, dict) for r in obj):
            records.append((prefix or "records", obj))
        else:
            for i, v in enumerate(obj):
                s, r = _flatten(v, f"{prefix}[{i}]")
                scalars += s or [(f"{prefix}[{i}]", v)]
                records += r
    else:
        scalars.append((prefix or "value", obj))
    return scalars, records


def _scalar_list(v: Any) -> bool:
    return isinstance(v, list) and all(not isinstance(x, dict | list) for x in v)


def artifact_blocks(reports: Path, art: Artifact) -> list[Block]:
    """Render any CSV, JSON or PNG artifact generically, or mark it missing/unreadable."""
    path = reports / art.rel
    if not path.is_file():
        return [missing(art.title, art.hint())]
    where = f"reports/{art.rel}"
    try:
        if path.suffix == ".csv":
            return [table(pd.read_csv(path), art.title, where)]
        if path.suffix == ".json":
            scalars, records = _flatten(json.loads(path.read_text(encoding="utf-8")))
            blocks = []
            if scalars:
                kv = pd.DataFrame([(k, fmt(v, 4)) for k, v in scalars], columns=["key", "value"])
                blocks.append(table(kv, art.title, where))
            for key, recs in records:
                blocks.append(table(pd.DataFrame(recs), f"{art.title}: {key}", where))
            return blocks or [text("(empty)", art.title)]
        if path.suffix == ".png":
            return [figure(path, art.title, where)]
    except (ValueError, OSError, pd.errors.ParserError, UnicodeDecodeError) as exc:
        return [Block("missing", art.title, caption=f"unreadable {where}: {exc}")]
    return [text(f"{where} (not rendered: unknown file type)", art.title)]


def _load_json(path: Path) -> Any | None:
    return json.loads(path.read_text(encoding="utf-8")) if path.is_file() else None


# --------------------------------------------------------------------------- sections

class Inputs:
    """This area's own artifacts (stats and figures), loaded once; None when absent."""

    def __init__(self, reports: Path) -> None:
        self.reports = reports
        st = reports / "stats"
        self.participants = _load_json(st / "participants.json")
        self.summary = _load_json(st / "summary.json")
        self.paired = _load_json(st / "paired.json")
        self.likert = _load_json(st / "likert.json")
        self.paper = _load_json(st / "paper.json")
        self.config = _load_json(st / "config.json")
        self.outcomes = (pd.read_csv(st / "outcomes.csv") if (st / "outcomes.csv").is_file()
                         else None)
        self.figures = _load_json(reports / "figures" / "study_figures.json")

    def stats_ready(self) -> bool:
        return all(x is not None for x in (self.participants, self.summary, self.paired,
                                           self.likert, self.paper, self.outcomes))


def _missing_stats(title: str) -> Block:
    return missing(title, f"missing (run make {STATS_MAKE})")


def _provenance(p: Any) -> str:
    if isinstance(p, dict):
        return str(p.get("citation") or next(iter(p.values()), ""))
    return str(p)


def dataset_section(inp: Inputs) -> Section:
    sec = Section("dataset", "Dataset summary",
                  "Participants come from two roots that are analysed separately and never "
                  "pooled: dataset/participants/ (committed, real) and "
                  "dataset/derived/simulated/participants/ (generated by the simulation "
                  "stage).")
    if not inp.stats_ready():
        sec.blocks.append(_missing_stats("Participants"))
        return sec
    for source in schema.SOURCES:
        rows = inp.participants.get(source, [])
        if not rows:
            hint = "" if source == "real" else f" (run make {SIM_MAKE})"
            sec.blocks.append(missing(f"{source.capitalize()} participants",
                                      f"missing{hint}: no {source} participants found"))
            continue
        df = pd.DataFrame([{
            "id": r["id"], "provenance": _provenance(r["provenance"]),
            "mapping order": " then ".join(r["mapping_order"]) or "unknown",
            "tasks": ", ".join(str(t) for t in r["tasks"]), "trials": r["n_trials"],
            "failed attempts": r["n_failures"],
            "Likert answers": r["n_likert"] or "none",
            "Q3-Q5 answers": ", ".join(r["free_text"]) or "none",
            "calibration": r["calibration"] or "none"} for r in rows])
        sec.blocks.append(table(df, f"{source.capitalize()} participants ({len(rows)})"))
    lk = inp.likert.get("real", {})
    if lk.get("status") == "absent":
        sec.blocks.append(text(f"Likert answers of the real participants: {lk['reason']}.",
                               "Likert answers"))
    return sec


def trials_section(inp: Inputs) -> Section:
    sec = Section("trials", "Trials in the paper's layout",
                  "As Table 4 of the paper: one cell per participant, task and mapping; each "
                  "F is a failed attempt before the timed success (s). The summary rows are "
                  "recomputed from the cells; the paper's row printed as 'mean' equals the "
                  "median row here, its 'mean/atm' the median/atm row.")
    if not inp.stats_ready():
        sec.blocks.append(_missing_stats("Trial table"))
        return sec
    for source in schema.SOURCES:
        o = inp.outcomes[inp.outcomes["source"] == source]
        if o.empty:
            sec.blocks.append(missing(f"{source.capitalize()} trials",
                                      f"missing (run make {SIM_MAKE})" if source != "real"
                                      else "missing: no real participants"))
            continue
        lay = paper_layout(o)
        lay.columns = [f"{schema.SHORT[m]} {t}" for m, t in lay.columns]
        sec.blocks.append(table(lay, f"{source.capitalize()} participants: duration (s) per "
                                     "task, NA-PM tasks 1-5 then TPS-PM tasks 1-5", index=True))
    return sec


def _summary_table(rows: list[dict[str, Any]]) -> pd.DataFrame:
    df = pd.DataFrame(rows)
    keep = ["task", "mapping", "n_completed", "mean_s", "median_s", "std_s", "failures",
            "participants_with_failure", "atm", "mean_per_atm", "median_per_atm"]
    return df[keep].rename(columns={
        "n_completed": "n", "mean_s": "mean (s)", "median_s": "median (s)", "std_s": "std (s)",
        "participants_with_failure": "participants failing", "mean_per_atm": "mean/atm (s)",
        "median_per_atm": "median/atm (s)"})


def _paired_rows(block: dict[str, Any]) -> pd.DataFrame:
    rows = []
    entries = [(f"task {r['task']}", r) for r in block["tasks"]]
    entries += [("overall (per participant, s/atm)", block["overall"]),
                ("failed attempts per participant", block["failures"])]
    for name, r in entries:
        if r.get("status") != "ok":
            rows.append({"comparison": name, "n": r["n"], "note": r.get("status", "")})
            continue
        e, tt, w = r["effect"], r["ttest"], r["wilcoxon"]
        rows.append({
            "comparison": name, "n": r["n"], "mean NA-PM": fmt(r["mean_na"]),
            "mean TPS-PM": fmt(r["mean_tps"]), "mean diff": fmt(r["mean_diff"]),
            "95% CI diff": f"[{fmt(tt['mean_diff_ci'][0])}, {fmt(tt['mean_diff_ci'][1])}]",
            "t (dof)": f"{fmt(tt['t'])} ({fmt(tt['dof'], 0)})", "p": fmt(tt["p"]),
            "p Holm": fmt(tt.get("p_holm")) if "p_holm" in tt else "",
            "Wilcoxon W": fmt(w["W"], 1), "p (W)": fmt(w["p"]),
            "p (W) Holm": fmt(w.get("p_holm")) if "p_holm" in w else "",
            "d_z [95% CI]": f"{fmt(e['dz'], 2)} [{fmt(e['dz_ci'][0], 2)}, "
                            f"{fmt(e['dz_ci'][1], 2)}]",
            "BF10": fmt(r["bf10"], 2), "note": ""})
    return pd.DataFrame(rows)


def stats_section(inp: Inputs) -> Section:
    sec = Section("stats", "Statistics",
                  "Differences are TPS-PM minus NA-PM. Per task the paired tests use the "
                  "participants who completed the task with both mappings; 'overall' averages "
                  "each participant's duration per atomic movement over the tasks. Holm "
                  "corrects across the five tasks. d_z: mean difference / SD of differences, "
                  "exact noncentral-t CI. BF10: JZS Bayes factor (Cauchy prior r = 0.707).")
    if not inp.stats_ready():
        sec.blocks.append(_missing_stats("Statistics"))
        return sec
    paper = inp.paper
    if paper.get("status") == "ok":
        pt = paper["paper_ttest"]
        sec.blocks.append(text(
            f"<p><b>Paper's t-test reproduced:</b> {html.escape(pt['test'])} over the "
            f"{html.escape(pt['quantity'])}: t = {fmt(pt['t'], 4)}, dof = {fmt(pt['dof'], 0)}, "
            f"p = {fmt(pt['p'], 5)} (paper: p = {pt['paper_p']}). {html.escape(pt['note'])}. "
            "The tasks, not the participants, are the samples of this test.</p>",
            "The paper's t-test (paper_ttest)", raw_html=True))
        cand = pd.DataFrame([{"quantity": c["quantity"], "test": c["test"],
                              "t": fmt(c["t"], 4), "dof": fmt(c["dof"], 2),
                              "p": fmt(c["p"], 5), "reproduces 0.899": fmt(c["reproduces_paper"])}
                             for c in paper["ttest_candidates"]])
        sec.blocks.append(table(cand, "Every reading of the paper's t-test tried",
                                "reports/stats/paper.json ttest_candidates"))
        rows = []
        for row, v in paper["table4_rows"].items():
            rows.append({"Table 4 row": row, "verdict": v["verdict"],
                         "statistics matching every cell": ", ".join(v["matching_statistics"])
                         or "none"})
        sec.blocks.append(table(pd.DataFrame(rows), "Table 4 summary rows recomputed",
                                "reports/stats/paper.json table4_rows"))
    else:
        sec.blocks.append(missing("The paper's t-test", paper.get("reason", "missing")))
    for source in schema.SOURCES:
        label = source.capitalize()
        s = inp.summary.get(source, {})
        if s.get("status") != "ok":
            sec.blocks.append(missing(f"{label} participants: statistics",
                                      f"missing (run make {SIM_MAKE})" if source != "real"
                                      else s.get("reason", "missing")))
            continue
        sec.blocks.append(table(_summary_table(s["rows"]),
                                f"{label} participants: per task and mapping",
                                "timed successes; std with ddof = 1"))
        p = inp.paired[source]
        sec.blocks.append(table(_paired_rows(p), f"{label} participants: paired analysis",
                                "paired t-test and Wilcoxon signed-rank (TPS-PM minus NA-PM); "
                                f"with n = 5 the smallest two-sided Wilcoxon p is "
                                f"{fmt(2 / 2 ** 5, 4)}"))
        pw = p["power"]
        pw_rows = pd.DataFrame([
            {"effect": f"observed d_z = {fmt(pw['observed_dz'], 2)} (overall)",
             "design": "paired", "participants for 80% power":
                 pw["n_paired_at_observed"] if pw["n_paired_at_observed"] is not None
                 else pw["n_paired_at_observed_note"]},
            {"effect": f"medium d = {pw['medium_d']}", "design": "paired (d_z)",
             "participants for 80% power": pw["n_paired_at_medium"]},
            {"effect": f"medium d = {pw['medium_d']}", "design": "independent groups (per group)",
             "participants for 80% power": pw["n_per_group_independent_at_medium"]}])
        sec.blocks.append(table(pw_rows, f"{label} participants: power analysis",
                                f"two-sided alpha = {pw['alpha']}"))
        sec.blocks.extend(_likert_blocks(inp.likert.get(source, {}), label))
    return sec


def _likert_blocks(lk: dict[str, Any], label: str) -> list[Block]:
    if lk.get("status") != "ok":
        return [text(f"{label} participants: no Likert statistics ({lk.get('reason', '')}).",
                     f"{label} participants: Likert")]
    rows = []
    for q, per in lk["questions"].items():
        w = per["wilcoxon"]
        for m in schema.MAPPINGS:
            rows.append({"question": q, "mapping": m, "n": per[m]["n"],
                         "median": fmt(per[m]["median"], 1),
                         "IQR": f"{fmt(per[m]['q1'], 2)}-{fmt(per[m]['q3'], 2)} "
                                f"({fmt(per[m]['iqr'], 2)})",
                         "Wilcoxon TPS vs NA": (f"W = {fmt(w['W'], 1)}, p = {fmt(w['p'])}, "
                                                f"n = {w['n_pairs']}" if w["status"] == "ok"
                                                else w["status"])})
    sim = " (simulated answers, from the simulation's response model)" \
        if label == "Simulated" else ""
    without = lk.get("participants_without_likert") or []
    note = f"no Likert answers for {', '.join(without)}" if without else ""
    return [table(pd.DataFrame(rows), f"{label} participants: Likert{sim}", note)]


def figures_section(inp: Inputs) -> Section:
    sec = Section("figures", "Study figures")
    if inp.figures is None:
        sec.blocks.append(missing("Study figures", f"missing (run make {FIGURES_MAKE})"))
        return sec
    for f in inp.figures["figures"]:
        path = inp.reports / "figures" / f["path"]
        title = f"{f['kind'].capitalize()}, {f['source']} participants"
        if path.is_file():
            sec.blocks.append(figure(path, title, f["caption"]))
        else:
            sec.blocks.append(missing(title, f"missing (run make {FIGURES_MAKE})"))
    for s in inp.figures["skipped"]:
        sec.blocks.append(text(f"Not drawn: {s['kind']} ({s['source']}): {s['reason']}."))
    return sec


def artifacts_section(reports: Path, sid: str, title: str, intro: str,
                      arts: tuple[Artifact, ...]) -> Section:
    sec = Section(sid, title, intro)
    for art in arts:
        sec.blocks.extend(artifact_blocks(reports, art))
    return sec


def classifier_section(reports: Path) -> Section:
    """The paper's central comparison first (best CNN, best LRCN, trivial baseline per
    protocol), then every classifier artifact as it is."""
    sec = Section("classifier", "Hand-state classifier",
                  "Grid search of CNN and LRCN classifiers, 2-fold cross-validation "
                  "(paper Tables 1-3).")
    summary = _load_json(reports / CLASSIFIER[3].rel)
    if isinstance(summary, dict) and isinstance(summary.get("protocols"), dict):
        rows = []
        for protocol, d in summary["protocols"].items():
            row: dict[str, Any] = {"protocol": protocol}
            for fam in ("cnn", "lrcn"):
                best = d.get(fam) or {}
                row[f"best {fam.upper()}"] = best.get("cid")
                row[f"{fam.upper()} accuracy (%)"] = best.get("accuracy")
                row[f"{fam.upper()} loss"] = best.get("loss")
            row["baseline accuracy (%)"] = (d.get("baseline") or {}).get("accuracy")
            row["LRCN beats CNN"] = fmt(d.get("lrcn_beats_cnn"))
            rows.append(row)
        sec.blocks.append(table(pd.DataFrame(rows), "CNN vs LRCN vs baseline",
                                f"reports/{CLASSIFIER[3].rel}; baseline: a threshold on the "
                                "crop's hand-pixel fraction fitted on the training fold"))
    from pipeline.classify.generalise import comparison_table

    gen = comparison_table(summary if isinstance(summary, dict) else None,
                           _load_json(reports / "tables" / "generalisation.json"))
    if gen is not None:  # the generalisation protocol beside the paper's (docs/classifier.md)
        sec.blocks.append(table(gen, "CNN vs LRCN vs baseline: paper protocol and generalisation",
                                "reports/tables/generalisation.json; unseen simulated people in "
                                "teleoperation poses, other sensor profiles, real SR305 palms"))
        for png, title in (("classifier_reliability.png", "Reliability of P(closed)"),
                           ("real_open_palms.png", "Real open palms (SR305) with P(closed)")):
            if (reports / "figures" / png).is_file():
                sec.blocks.append(figure(reports / "figures" / png, title,
                                         f"reports/figures/{png}"))
    for art in CLASSIFIER:
        sec.blocks.extend(artifact_blocks(reports, art))
    return sec


def simulation_section(inp: Inputs) -> Section:
    sec = artifacts_section(inp.reports, "simulation", "Simulated cohort",
                            "Participants simulated teleoperating through this project's own "
                            "parts; their statistics are in the sections above, labelled "
                            "'Simulated', never pooled with the real ones.", ())
    ready = inp.stats_ready() and inp.summary.get("simulated", {}).get("status") == "ok"
    if ready:
        ids = inp.summary["simulated"]["participants"]
        sec.blocks.append(text(f"{len(ids)} simulated participants: {', '.join(ids)}.",
                               "Cohort"))
    else:
        sec.blocks.append(missing("Cohort", f"missing (run make {SIM_MAKE}): no simulated "
                                            "participants in dataset/derived/simulated/"))
    for art in SIMULATION:
        sec.blocks.extend(artifact_blocks(inp.reports, art))
    return sec


# --------------------------------------------------------------------------- paper vs run

def _acc_column(df: pd.DataFrame) -> str | None:
    names = {c.lower(): c for c in df.columns}
    for want in ("accuracy", "accuracy_pct", "acc", "test_accuracy", "mean_accuracy"):
        if want in names:
            return names[want]
    cands = [c for c in df.columns if "acc" in c.lower() and "std" not in c.lower()]
    return cands[0] if cands else None


def _as_pct(x: float) -> float:
    return 100.0 * x if x <= 1.0 else x  # accuracies stored as fractions are shown in %


def _seq_column(df: pd.DataFrame) -> str | None:
    for c in df.columns:
        low = c.lower().replace(" ", "_")
        if low in ("n", "seq_len", "sequence_len", "sequence_length", "seqlen", "window",
                   "sequence_len.") or "seq" in low:
            return c
    return None


def _csv_best(reports: Path, art: Artifact) -> tuple[str, str]:
    """(this run's value, note) for the best accuracy of a classifier table."""
    path = reports / art.rel
    if not path.is_file():
        return art.hint(), ""
    try:
        df = pd.read_csv(path)
    except (ValueError, pd.errors.ParserError) as exc:
        return f"unreadable reports/{art.rel}: {exc}", ""
    col = _acc_column(df)
    if col is None or df.empty:
        return f"no accuracy column in reports/{art.rel} (columns: {', '.join(df.columns)})", ""
    return fmt(_as_pct(float(df[col].max())), 4), f"max of column {col!r}"


def paper_vs_run_section(inp: Inputs, ref: dict[str, Any]) -> Section:
    sec = Section("paper", "Paper vs this run",
                  "The paper's published numbers (from analysis/paper_reference.json: a "
                  "reference, not results) beside the values this run computed from its "
                  "artifacts.")
    rows: list[dict[str, str]] = []
    t4 = ref["table4"]["rows"]
    ok = inp.stats_ready() and inp.paper.get("status") == "ok"
    for row, per in t4.items():
        for mapping in schema.MAPPINGS:
            paper_vals = ", ".join(fmt(float(v), 1) if row != "atm" else str(v)
                                   for v in per[mapping])
            if not ok:
                rows.append({"quantity": f"Table 4 '{row}' {mapping} (tasks 1-5)",
                             "paper": paper_vals, "this run": f"missing (run make {STATS_MAKE})",
                             "agreement": ""})
                continue
            comp = inp.paper["table4_rows"][row]
            label = comp["label_statistic"]
            shown = [label] + [m for m in comp["matching_statistics"] if m != label]
            run = "; ".join(f"{name}: " + ", ".join(
                fmt(c["computed"], 0 if row == "atm" else 1)
                for c in comp["statistics"][name]["cells"] if c["mapping"] == mapping)
                for name in shown)
            rows.append({"quantity": f"Table 4 '{row}' {mapping} (tasks 1-5)",
                         "paper": paper_vals, "this run": run, "agreement": comp["verdict"]})
    if ok:
        pt = inp.paper["paper_ttest"]
        rows.append({"quantity": "t-test p (NA-PM vs TPS-PM, duration/atm)",
                     "paper": str(ref["ttest"]["p"]),
                     "this run": f"{fmt(pt['p'], 5)} (t = {fmt(pt['t'], 4)}, dof = "
                                 f"{fmt(pt['dof'], 0)})",
                     "agreement": "reproduced (truncated to 3 decimals)" if
                     pt["reproduces_paper"] else "not reproduced"})
    else:
        rows.append({"quantity": "t-test p (NA-PM vs TPS-PM, duration/atm)",
                     "paper": str(ref["ttest"]["p"]),
                     "this run": f"missing (run make {STATS_MAKE})", "agreement": ""})
    cl = ref["classifier"]
    for key, art in (("table1_best_cnn", CLASSIFIER[0]), ("table2_best_lrcn", CLASSIFIER[1])):
        value, note = _csv_best(inp.reports, art)
        rows.append({"quantity": f"best accuracy (%), {cl[key]['section']}",
                     "paper": fmt(cl[key]["accuracy_pct"], 4), "this run": value,
                     "agreement": note})
    rows.extend(_seqlen_rows(inp.reports, cl["table3_seqlen"]))
    lk = inp.likert.get("real", {}) if inp.likert else {}
    rows.append({"quantity": "Likert Q1/Q2 answers", "paper": "not published (boxplots only)",
                 "this run": ("real participants: none (not invented)" if lk.get("status") ==
                              "absent" else "see the Statistics section") if inp.likert
                 else f"missing (run make {STATS_MAKE})", "agreement": ""})
    sec.blocks.append(table(pd.DataFrame(rows), "Published numbers beside this run"))
    return sec


def _seqlen_rows(reports: Path, ref: dict[str, Any]) -> list[dict[str, str]]:
    art = CLASSIFIER[2]
    path = reports / art.rel
    df = None
    if path.is_file():
        try:
            df = pd.read_csv(path)
        except (ValueError, pd.errors.ParserError):
            df = None
    rows = []
    for r in ref["rows"]:
        q = f"LRCN accuracy (%) at sequence length {r['n']}, {ref['section']}"
        if df is None:
            value = art.hint() if not path.is_file() else f"unreadable reports/{art.rel}"
        else:
            scol, acol = _seq_column(df), _acc_column(df)
            hit = df[df[scol] == r["n"]] if scol and acol else pd.DataFrame()
            value = (fmt(_as_pct(float(hit[acol].max())), 4) if not hit.empty else
                     f"no row with sequence length {r['n']} in reports/{art.rel}")
        rows.append({"quantity": q, "paper": fmt(r["accuracy_pct"], 4), "this run": value,
                     "agreement": ""})
    return rows


# --------------------------------------------------------------------------- render

def build(reports: Path, ref: dict[str, Any] | None = None) -> dict[str, Any]:
    """Template context: every section, in order."""
    ref = ref or load_reference()
    inp = Inputs(reports)
    sections = [
        dataset_section(inp),
        trials_section(inp),
        stats_section(inp),
        figures_section(inp),
        classifier_section(reports),
        artifacts_section(reports, "mapping", "Calibration QA and NA-PM vs TPS-PM",
                          "Per-participant calibration verdicts and the comparison of the "
                          "naive affine and thin-plate-spline mappings.", MAPPING),
        simulation_section(inp),
        paper_vs_run_section(inp, ref),
    ]
    inputs = (inp.config or {}).get("inputs", {})
    return {"title": "User study report", "paper": ref["paper"], "sections": sections,
            "inputs": inputs, "n_missing": sum(s.n_missing for s in sections)}


def render(context: dict[str, Any]) -> str:
    env = Environment(loader=FileSystemLoader(TEMPLATES), autoescape=True,
                      undefined=StrictUndefined, trim_blocks=True, lstrip_blocks=True)
    return env.get_template("study_report.html.j2").render(**context)


def write_report(reports: Path, out: Path) -> dict[str, Any]:
    context = build(reports)
    page = render(context)
    with atomic_path(out, suffix=".html") as tmp:
        tmp.write_text(page, encoding="utf-8")
    return context


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--reports", type=Path, default=Path("reports"),
                        help="folder holding every stage's artifacts (default reports)")
    parser.add_argument("--out", type=Path, default=None,
                        help="HTML file to write (default REPORTS/study_report.html)")


def run(args: argparse.Namespace) -> int:
    out = args.out or args.reports / "study_report.html"
    ctx = write_report(args.reports, out)
    print(f"wrote {out} ({len(ctx['sections'])} sections, {ctx['n_missing']} missing "
          "artifacts)")
    return 0
