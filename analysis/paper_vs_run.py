"""The paper's published numbers beside this run's: one record written by the stats stage.

``reports/stats/paper_vs_run.json`` holds ``rows`` with the declared columns ``quantity``,
``paper``, ``this_run``, ``agreement`` and ``source`` (all strings, for display), plus
``participants_used`` and ``notes``. Every "this run" value is read from a record of another
stage (``paper.json`` of this stage, the classifier stage's ``classifier_summary.json``); the
report renders the record as it is.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, Final

from analysis import schema
from study.errors import UserError
from study.jsonio import read_json

COLUMNS: Final[tuple[str, ...]] = ("quantity", "paper", "this_run", "agreement", "source")


def _num(x: Any, nd: int) -> str:
    return "n/a" if x is None else f"{float(x):.{nd}f}"


def _row(quantity: str, paper: str, run: str, agreement: str = "", source: str = "") -> dict:
    return dict(zip(COLUMNS, (quantity, paper, run, agreement, source), strict=True))


def read_classifier_summary(path: Path | None) -> tuple[dict[str, Any] | None, str]:
    """The classifier stage's summary record, or (None, why it is not there)."""
    if path is None or not path.is_file():
        return None, "missing (run make grid)"
    try:
        doc = read_json(path)
    except UserError as exc:
        return None, f"unreadable {exc}"
    if not isinstance(doc, dict) or not isinstance(doc.get("protocols"), dict):
        return None, f"{path}: no 'protocols' record"
    return doc, ""


def table4_rows(paper: dict[str, Any], ref: dict[str, Any]) -> list[dict[str, str]]:
    rows = []
    for row, per in ref["table4"]["rows"].items():
        for mapping in schema.MAPPINGS:
            printed = ", ".join(str(v) if row == "atm" else _num(v, 1) for v in per[mapping])
            q = f"Table 4 '{row}' {mapping} (tasks 1-5)"
            if paper.get("status") != "ok":
                rows.append(_row(q, printed, paper.get("reason", "missing"), "", "paper.json"))
                continue
            comp = paper["table4_rows"][row]
            label = comp["label_statistic"]
            shown = [label] + [m for m in comp["matching_statistics"] if m != label]
            run = "; ".join(f"{name}: " + ", ".join(
                _num(c["computed"], 0 if row == "atm" else 1)
                for c in comp["statistics"][name]["cells"] if c["mapping"] == mapping)
                for name in shown)
            rows.append(_row(q, printed, run, comp["verdict"], "paper.json table4_rows"))
    return rows


def ttest_row(paper: dict[str, Any], ref: dict[str, Any]) -> dict[str, str]:
    q = "t-test p (NA-PM vs TPS-PM, duration/atm)"
    if paper.get("status") != "ok":
        return _row(q, str(ref["ttest"]["p"]), paper.get("reason", "missing"), "", "paper.json")
    pt = paper["paper_ttest"]
    verdict = ("reproduced (the paper's value is this p truncated to 3 decimals)"
               if pt["reproduces_paper"] else "not reproduced")
    return _row(q, str(ref["ttest"]["p"]),
                f"{pt['p']:.5f} (t = {pt['t']:.4f}, dof = {pt['dof']:.0f})", verdict,
                "paper.json paper_ttest")


def classifier_rows(summary: dict[str, Any] | None, why: str, ref: dict[str, Any],
                    dataset: str = "data of this run") -> list[dict[str, str]]:
    """Best CNN, best LRCN and the sequence-length rows (episode protocol, as the paper)."""
    cl = ref["classifier"]
    src = "classifier_summary.json"
    ep = (summary or {}).get("protocols", {}).get("episode") if summary else None
    if summary is None:
        run_note = why
    elif ep is None:
        run_note = "not run: the data allow no folds by episode (person-wise folds only)"
    else:
        run_note = ""
    data = f"profile {summary.get('profile')}" if summary else ""
    rows = []
    for key, fam in (("table1_best_cnn", "cnn"), ("table2_best_lrcn", "lrcn")):
        best = (ep or {}).get(fam)
        run = run_note or (_num(best["accuracy"], 4) + f" ({best['cid']})" if best else
                           f"no complete {fam.upper()} configuration")
        rows.append(_row(f"best accuracy (%), {cl[key]['section']}",
                         _num(cl[key]["accuracy_pct"], 4), run,
                         f"{data}; {dataset}" if data and not run_note else "",
                         f"{src} protocols.episode.{fam}.accuracy"))
    seq = {int(r["sequence_len"]): r for r in (summary or {}).get("seqlen", [])
           if "sequence_len" in r}
    for r in cl["table3_seqlen"]["rows"]:
        hit = seq.get(int(r["n"]))
        if run_note:
            run = run_note
        elif hit is None or hit.get("accuracy") is None:
            run = f"no row with sequence length {r['n']}"
        else:
            run = _num(hit["accuracy"], 4)
        rows.append(_row(f"LRCN accuracy (%) at sequence length {r['n']}, "
                         f"{cl['table3_seqlen']['section']}", _num(r["accuracy_pct"], 4), run,
                         f"{data}; {dataset}" if data and not run_note else "",
                         f"{src} seqlen[].accuracy"))
    return rows


def dataset_words(run_info: Path | None) -> str:
    """Which episodes the classifier was trained on, from the run record Make writes."""
    run: Any = None
    if run_info is not None and run_info.is_file():
        try:
            run = read_json(run_info)
        except UserError:
            run = None
    if not isinstance(run, dict):
        return "data of this run (no run record)"
    if run.get("dataset") == "user":
        return f"your recordings in {run.get('episodes')}, not the paper's"
    return "synthetic episodes, not the paper's real recordings"


def build(paper: dict[str, Any], likert: dict[str, Any], recorded_ids: list[str],
          classifier: Path | None, ref: dict[str, Any],
          run_info: Path | None = None) -> dict[str, Any]:
    """The record: rows in ``COLUMNS`` order, the participants the comparison used, notes.

    recorded_ids: the participants under the participants root (real and example ones).
    """
    used = list(ref["table4"]["participants"])
    others = [p for p in recorded_ids if p not in used]
    notes = []
    if others:
        notes.append(f"Paper vs this run uses {', '.join(used)} only (the paper's "
                     f"participants); {', '.join(others)} are in the other sections.")
    summary, why = read_classifier_summary(classifier)
    lk = likert.get("real", {})
    rows = [*table4_rows(paper, ref), ttest_row(paper, ref),
            *classifier_rows(summary, why, ref, dataset_words(run_info)),
            _row("Likert Q1/Q2 answers", "not published (boxplots only)",
                 "real participants: none (not invented)" if lk.get("status") == "absent"
                 else "see the Statistics section", "", "likert.json real")]
    return {"columns": list(COLUMNS), "rows": rows, "participants_used": used,
            "other_participants": others, "notes": notes,
            "classifier_profile": (summary or {}).get("profile")}
