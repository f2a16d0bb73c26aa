"""The report's simulated-study section: findings, figures, one table per question.

Records read (and only rendered): ``reports/simulation/fit.json`` (``pipeline simulate fit``,
written by ``make bench``), ``power.json``, ``summary.json`` and ``paper_power.json``
(``python -m analysis power``). Each finding is a sentence built from a record, with its
caveat; the figures are drawn from the same records; the raw files are linked.
"""

from __future__ import annotations

import io
from pathlib import Path
from typing import TYPE_CHECKING, Any, Final

import pandas as pd

from analysis.render import Block, figure, figure_png, fmt, links, missing, note, table, text
from study.errors import UserError
from study.jsonio import read_json

if TYPE_CHECKING:
    from matplotlib.figure import Figure

MAPS: Final[tuple[str, str]] = ("NA-PM", "TPS-PM")
RAW: Final[tuple[str, ...]] = ("simulation/fit.json", "simulation/fit.csv",
                               "simulation/power.json", "simulation/power.csv",
                               "simulation/paper_power.json", "simulation/summary.json")
BENCH_HINT: Final[str] = "missing (run make bench: reports/simulation/fit.json)"
POWER_HINT: Final[str] = "missing (run make reports/simulation/power.json)"


def _load(path: Path) -> dict[str, Any] | None:
    try:
        doc = read_json(path) if path.is_file() else None
    except UserError:
        return None
    return doc if isinstance(doc, dict) else None


def _n(x: float | None) -> str:
    """A participant count for display ('n/a' when none)."""
    return "n/a" if x is None else str(int(x))


def span(lo: float | None, hi: float | None, nd: int = 2) -> str:
    """'lo–hi' at ``nd`` decimals (a bound a rounding error off 0 reads 0.00); 'lo to hi'
    when a bound is negative, where a dash after a minus sign reads as a second minus."""
    def one(v: float | None) -> str:
        return fmt(v, nd) if v is None else f"{round(v, nd) or 0.0:.{nd}f}"  # no -0.00
    negative = any(v is not None and round(v, nd) < 0 for v in (lo, hi))
    return f"{one(lo)}{' to ' if negative else '–'}{one(hi)}"


# --------------------------------------------------------------------------- findings

def hit_finding(fit: dict[str, Any]) -> str:
    a, b = fit["tps_from_na"], fit["na_from_tps"]
    return (f"Fitted on NA-PM, the model predicts the paper's TPS-PM median per atomic "
            f"movement in {a['hits']} of 5 tasks; fitted on TPS-PM, it predicts NA-PM in "
            f"{b['hits']} of 5. A hit is the paper's value inside the predicted 95 % interval "
            "with that interval no wider than a 5-person median's at the paper's own "
            "between-person spread. Caveat: that spread is estimated from five people, so "
            "the allowed width is itself uncertain (an SD from five values: 0.6–2.9 times).")


def penalty_finding(fit: dict[str, Any]) -> str:
    diffs = [c["mean_diff_s_per_atm"] for c in fit["model_says"]["per_task"]]
    oe = fit["tps_from_na"]["overall_effect"]
    where = "inside" if oe["inside"] else "outside"
    if oe["inside"]:
        caveat = "the paper's effect is within what this fit allows"
    elif oe["sim_median"] > oe["paper_s_per_atm"]:
        caveat = "the model predicts a TPS-PM penalty that the paper's participants do not show"
    else:
        caveat = ("the model predicts a smaller TPS-PM − NA-PM difference than the paper's "
                  "participants show")
    return (f"Fitted on NA-PM, the model predicts a TPS-PM − NA-PM difference of "
            f"{fmt(min(diffs), 2)} to {fmt(max(diffs), 2)} s per atomic movement per task; the "
            f"paper's mean paired difference over tasks, {fmt(oe['paper_s_per_atm'], 2)} s, "
            f"lies {where} that fit's 95 % interval ({span(oe['lo95'], oe['hi95'])} s). "
            f"Caveat: {caveat}; a fit on one mapping cannot identify a mechanism that acts "
            "on the other mapping only.")


def loto_finding(fit: dict[str, Any]) -> str:
    j = fit["joint"]
    lo, th = j["loto"], j["theta"]
    oe = j["overall_effect"]
    return (f"Fitted on four tasks of both mappings and predicting the fifth, the model's "
            f"interval of the paired TPS-PM − NA-PM difference holds the paper's in "
            f"{lo['inside']} of 5 tasks and hits {lo['hits']} of 5 (no wider than the "
            f"paper's own 5-person interval of that difference). On all five tasks the joint "
            f"fit chose time × {fmt(th['time'], 2)}, noise × {fmt(th['noise'], 2)}, tracker "
            f"jitter × {fmt(th.get('jitter', th['noise']), 2)}, spread {fmt(th['spread'], 2)}, "
            f"mapping affinity {fmt(th.get('affinity', 0.0), 2)}, affine "
            f"{fmt(th['affine'], 2)}, and its 95 % interval of the mean paired "
            f"difference ({span(oe['lo95'], oe['hi95'])} s) {'holds' if oe['inside'] else 'misses'}"
            f" the paper's {fmt(oe['paper_s_per_atm'], 2)} s. Caveat: the grid is coarse and "
            "the simulated pool small (fit.json: config), so a held-out interval is only as "
            "wide as that pool's people allow." + rule_power_sentence(lo))


def rule_power_sentence(loto: dict[str, Any]) -> str:
    """How often the hit rule passes a model equal to the truth (empty for records made
    before it was measured)."""
    rp = loto.get("rule_power")
    if not rp:
        return ""
    pm, ex = rp["pool_model"], rp["exact_model"]
    return (f" The rule itself is strict: a model equal to the truth, with normal people, hits "
            f"a cell with probability {fmt(pm['hit'], 2)} at this pool of {rp['pool']} "
            f"({fmt(ex['hit'], 2)} with an exact interval), so it reaches {rp['target']} of "
            f"{rp['cells']} hits with probability {fmt(pm['target_chance'], 2)}; the allowed "
            "width is an SD of five values. With that width's upper 95 % bound instead, the "
            f"model hits {loto['hits_width_ci']} of 5, and a correct model would reach "
            f"{rp['target']} with probability {fmt(pm['target_chance_width_ci'], 2)}.")


def failure_finding(fit: dict[str, Any]) -> str:
    fb = fit["joint"]["failures_by_task"]
    paper = fit["paper"]
    pf = sum(sum(paper[m]["failures"]) for m in MAPS)
    pn = sum(sum(paper[m]["attempts"]) for m in MAPS)
    sim = ", ".join(f"{m} {fmt(100 * fb[m]['failed_fraction'], 1)} %" for m in MAPS)
    return (f"The joint fit's pool fails {sim} of its attempts with ideal hands (the paper: "
            f"{pf} of {pn}, {fmt(100 * pf / max(pn, 1), 1)} %); the paper's failed attempts "
            f"per task lie inside the simulated 5-person study's 95 % interval in "
            f"{fb['NA-PM']['tasks_inside']} of 5 NA-PM and {fb['TPS-PM']['tasks_inside']} of "
            "5 TPS-PM tasks. Caveat: the paper's counts are 0–3 per cell, so an interval "
            "that holds them says little, and the simulation's failures come from its "
            "physics of grasping and dropping (docs/simulation.md).")


def power_finding(paper_power: dict[str, Any], fit: dict[str, Any] | None) -> str:
    ov = paper_power["tasks"].get("overall")
    parts = []
    if ov and ov.get("status") == "ok":
        at = {r["effect_s_per_atm"]: r for r in ov["sample_sizes"]}
        e = min(at, key=lambda v: abs(v - 0.5))
        r = at[e]
        parts.append(
            f"From the paper's own variances (its participants' mixed model), a true overall "
            f"TPS-PM − NA-PM effect of {fmt(e, 2)} s per atomic movement needs {_n(r['n'])} "
            f"participants for {fmt(100 * paper_power['target_power'], 0)} % power "
            f"({_n(r['n_low'])}–{_n(r['n_high'])} over the SD's 95 % interval); the "
            f"paper's observed effect is {fmt(ov['effect_s_per_atm'], 2)} s (95 % CI "
            f"{span(*ov['effect_ci95'])}). This assumes people vary as the paper's five did "
            "and leaves the true effect to the reader.")
    if fit is not None:
        ns = [c["n_for_power"] for c in fit["model_says"]["per_task"]
              if c["n_for_power"] is not None]
        if ns:
            parts.append(
                f"The model's own analysis (model_says) needs {_n(min(ns))}–{_n(max(ns))} "
                "participants per task; it assumes that the TPS-PM penalty the model predicts "
                "is the true effect.")
    return " ".join(parts)


# --------------------------------------------------------------------------- figures

def _png(fig: Figure) -> bytes:
    import matplotlib.pyplot as plt

    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=100)
    plt.close(fig)
    return buf.getvalue()


def power_png(power: dict[str, Any] | None, paper_power: dict[str, Any] | None) -> bytes:
    """Left: the simulated pool's power per n and task (Wilson 95 % band). Right: the
    participants for the target power per true effect from the paper's variances (band:
    the SD's 95 % interval), each task's observed effect marked and the overall CI shaded."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    have_paper = paper_power is not None and paper_power.get("status") == "ok"
    panels = int(power is not None) + int(have_paper)
    fig, axes = plt.subplots(1, panels, figsize=(5.5 * panels, 3.8), squeeze=False)
    a = axes[0][0]
    b = axes[0][-1]
    if power is not None:
        for key, v in power["tasks"].items():
            c = pd.DataFrame(v["curve"]).dropna(subset=["power"])
            line, = a.plot(c["n"], c["power"], marker=".", label=f"task {key}")
            a.fill_between(c["n"], c["ci_low"], c["ci_high"], color=line.get_color(), alpha=0.15)
        a.axhline(power.get("target_power", 0.8), color="grey", lw=0.8, ls="--")
        a.set_xlabel("participants")
        a.set_ylabel("power (resampled studies)")
        a.set_title("simulated pool: power of the paired t-test", fontsize=9)
        a.legend(fontsize=7)
    if have_paper:
        assert paper_power is not None
        for key, v in paper_power["tasks"].items():
            if v.get("status") != "ok":
                continue
            s = pd.DataFrame(v["sample_sizes"])
            line, = b.plot(s["effect_s_per_atm"], s["n"], marker=".",
                           label=f"task {key}" if key != "overall" else "overall",
                           lw=2.2 if key == "overall" else 1.0)
            b.fill_between(s["effect_s_per_atm"], s["n_low"], s["n_high"].fillna(5000),
                           color=line.get_color(), alpha=0.08)
            e = v["effect_s_per_atm"]
            if e is not None and s["effect_s_per_atm"].min() <= abs(e) <= \
                    s["effect_s_per_atm"].max():
                b.axvline(abs(e), color=line.get_color(), lw=0.8, ls=":")
            if key == "overall":
                lo, hi = v["effect_ci95"]
                b.axvspan(max(lo, 0.0), hi, color=line.get_color(), alpha=0.07)
        b.set_yscale("log")
        b.set_xlabel("true TPS-PM − NA-PM effect (s / atomic movement)")
        b.set_ylabel(f"participants for {fmt(100 * paper_power['target_power'], 0)} % power")
        b.set_title("from the paper's variances (dotted: observed; shaded: overall 95 % CI)",
                    fontsize=9)
        b.legend(fontsize=7)
    fig.tight_layout()
    return _png(fig)


def failures_png(fit: dict[str, Any]) -> bytes:
    """Failed fraction of attempts per task and mapping: paper and the joint fit's pool,
    Wilson 95 % intervals."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    fb = fit["joint"]["failures_by_task"]
    fig, axes = plt.subplots(1, 2, figsize=(10, 3.2), sharey=True)
    for ax, m in zip(axes, MAPS, strict=True):
        rows = fb[m]["tasks"]
        x = np.array([r["task"] for r in rows], float)
        for dx, who, col in ((-0.12, "paper", "k"), (0.12, "sim", "tab:red")):
            p = np.array([r[f"{who}_failed"] / max(r[f"{who}_attempts"], 1) for r in rows])
            lo = np.array([r[f"{who}_ci95"][0] for r in rows])
            hi = np.array([r[f"{who}_ci95"][1] for r in rows])
            # Wilson bounds of 0 of n (or n of n) sit a rounding error past p
            yerr = np.clip([p - lo, hi - p], 0.0, None)
            ax.errorbar(x + dx, p, yerr=yerr, fmt="o", color=col, capsize=3,
                        label="paper" if who == "paper" else "simulated (joint fit)")
        ax.set_title(f"{m}: paper inside the 5-person interval in {fb[m]['tasks_inside']}/5",
                     fontsize=9)
        ax.set_xticks(x)
        ax.set_xlabel("task")
    axes[0].set_ylabel("failed attempts / attempts")
    axes[0].legend(fontsize=7)
    fig.tight_layout()
    return _png(fig)


# --------------------------------------------------------------------------- tables

def hit_table(fit: dict[str, Any]) -> pd.DataFrame:
    rows = []
    for key in ("tps_from_na", "na_from_tps"):
        r = fit[key]
        for c in r["predicted"]:
            rows.append({"fit on": r["fit_on"], "predicted": r["predict"], "task": c["task"],
                         "paper s/atm": c["paper"], "simulated": c["sim_median"],
                         "95 % interval": span(c["lo95"], c["hi95"]),
                         "half-width": c["half_width_rel"],
                         "allowed (paper's spread)": c["half_width_at_paper_spread"],
                         "hit": c["hit"]})
    return pd.DataFrame(rows).round(3)


def loto_table(fit: dict[str, Any]) -> pd.DataFrame:
    rows = []
    for c in fit["joint"]["loto"]["cells"]:
        th = c["theta"]
        rows.append({"held-out task": c["task"], "paper TPS−NA s/atm": c["paper_diff"],
                     "simulated": c["sim_diff"], "95 % interval": span(c["lo95"], c["hi95"]),
                     "half-width": c["half_width"],
                     "paper's 5-person half-width": c["half_width_at_paper_spread"],
                     "NA-PM paper / sim": f"{fmt(c['NA-PM']['paper'], 2)} / "
                                          f"{fmt(c['NA-PM']['sim_median'], 2)}",
                     "TPS-PM paper / sim": f"{fmt(c['TPS-PM']['paper'], 2)} / "
                                           f"{fmt(c['TPS-PM']['sim_median'], 2)}",
                     "θ (time, jitter, spread, affinity, affine)":
                         f"{fmt(th['time'], 2)}, {fmt(th.get('jitter', th['noise']), 2)}, "
                         f"{fmt(th['spread'], 2)}, {fmt(th.get('affinity', 0.0), 2)}, "
                         f"{fmt(th['affine'], 2)}",
                     "hit": c["hit"],
                     "hit (width's 95 % bound)": c.get("hit_width_ci")})
    return pd.DataFrame(rows).round(3)


def power_table(paper_power: dict[str, Any], fit: dict[str, Any] | None) -> pd.DataFrame:
    """Rows: true effects (and the model's own); columns: tasks; cells: participants."""
    tasks = [k for k, v in paper_power["tasks"].items() if v.get("status") == "ok"]
    rows = []
    for i, e in enumerate(paper_power["effects_s_per_atm"]):
        row: dict[str, Any] = {"true effect s/atm": fmt(e, 2)}
        for k in tasks:
            r = paper_power["tasks"][k]["sample_sizes"][i]
            row[f"task {k}" if k != "overall" else "overall"] = (
                f"{_n(r['n'])} ({_n(r['n_low'])}–{_n(r['n_high'])})")
        rows.append(row)
    obs: dict[str, Any] = {"true effect s/atm": "paper's observed (95 % CI)"}
    for k in tasks:
        v = paper_power["tasks"][k]
        obs[f"task {k}" if k != "overall" else "overall"] = (
            f"{fmt(v['effect_s_per_atm'], 2)} ({span(*v['effect_ci95'])})")
    rows.append(obs)
    if fit is not None:
        own: dict[str, Any] = {"true effect s/atm": "model_says: n at the model's effect"}
        for c in fit["model_says"]["per_task"]:
            own[f"task {c['task']}"] = (f"{_n(c['n_for_power'])} at "
                                        f"{fmt(c['mean_diff_s_per_atm'], 2)}")
        rows.append(own)
    return pd.DataFrame(rows)


def failure_table(fit: dict[str, Any]) -> pd.DataFrame:
    rows = []
    for m in MAPS:
        for r in fit["joint"]["failures_by_task"][m]["tasks"]:
            rows.append({"mapping": m, "task": r["task"],
                         "paper failed/attempts": f"{r['paper_failed']}/{r['paper_attempts']}",
                         "paper 95 % (Wilson)": span(*r["paper_ci95"]),
                         "simulated failed/attempts": f"{r['sim_failed']}/{r['sim_attempts']}",
                         "simulated 95 % (Wilson)": span(*r["sim_ci95"]),
                         "5-person study 95 %": span(r["study_lo95"], r["study_hi95"], 0),
                         "paper inside": r["inside"]})
    return pd.DataFrame(rows)


def cohort_table(summary: dict[str, Any]) -> pd.DataFrame:
    rows = [{"task": k, "pairs": v.get("n"), "TPS−NA mean s": v.get("mean_diff"),
             "95 % CI": span(*(v.get("ci95") or (None, None))), "p": v.get("p"),
             "failures NA / TPS": (f"{v['failures'][MAPS[0]]} / {v['failures'][MAPS[1]]}"
                                   if "failures" in v else "")}
            for k, v in summary["tasks"].items()]
    return pd.DataFrame(rows).round(3)


# --------------------------------------------------------------------------- section

def simulation_blocks(reports: Path) -> list[Block]:
    """Findings, figures and tables of the simulated study, from its records."""
    sim = reports / "simulation"
    fit, power = _load(sim / "fit.json"), _load(sim / "power.json")
    paper_power, summary = _load(sim / "paper_power.json"), _load(sim / "summary.json")
    blocks: list[Block] = [note("Everything in this section is simulated: no number here "
                                "is a measurement of a person.")]
    try:
        findings = []
        if fit is not None:
            findings += [hit_finding(fit), penalty_finding(fit), loto_finding(fit),
                         failure_finding(fit)]
        if paper_power is not None and paper_power.get("status") == "ok":
            findings.append(power_finding(paper_power, fit))
    except (KeyError, TypeError, ValueError) as exc:
        return blocks + [missing("Findings", f"unreadable reports/simulation records ({exc}); "
                                             "rerun make bench and make simulate-power")]
    if findings:
        blocks += [text(f) for f in findings]
        blocks[1].title = "Findings"
    if fit is None:
        blocks.append(missing("Fit to the paper", BENCH_HINT))
    if paper_power is None or power is None:
        blocks.append(missing("Power analyses", POWER_HINT))
    # figures
    if power is not None or (paper_power is not None and paper_power.get("status") == "ok"):
        blocks.append(figure_png(power_png(power, paper_power), "Power",
                                 "the simulated pool's power per n (hand source of the "
                                 "cohort, Wilson 95 % bands) and the participants needed "
                                 "from the paper's variances (band over the SD's 95 % "
                                 "interval), where each record exists"))
    fit_png = sim / "fit.png"
    if fit_png.is_file():
        blocks.append(figure(fit_png, "Paper vs simulated per task and mapping",
                             "crosses: the paper's p1-p5; bars: 95 % intervals over "
                             "simulated cohorts of 5; right: leave one task out, both "
                             "mappings"))
    if fit is not None and "joint" in fit:
        blocks.append(figure_png(failures_png(fit), "Failed attempts per task",
                                 "paper and the joint fit's pool, Wilson 95 % intervals"))
    # one table per question
    if fit is not None:
        world = fit.get("world", "")
        blocks.append(table(hit_table(fit), "Does a fit on one mapping predict the other?",
                            f"median s/atm per task; fitted in the {world} world; half-widths "
                            "relative to the paper's value", fold=False))
        blocks.append(table(loto_table(fit), "Does the model predict a held-out task's "
                            "mapping effect?", "fitted on the other four tasks of both "
                            "mappings; half-widths in s/atm", fold=False))
        blocks.append(table(failure_table(fit), "Does it fail where the paper's participants "
                            "failed?", "joint fit's pool, ideal hand source", fold=False))
    if paper_power is not None and paper_power.get("status") == "ok":
        blocks.append(table(power_table(paper_power, fit), "How many participants would a "
                            "study need?", "participants for "
                            f"{fmt(100 * paper_power['target_power'], 0)} % power, two-sided "
                            f"α = {fmt(paper_power['alpha'], 2)} (range over the SD's 95 % "
                            "interval; n/a: more than 5000); " + paper_power["method"],
                            fold=False))
    if summary is not None and isinstance(summary.get("tasks"), dict):
        blocks.append(table(cohort_table(summary), "The simulated cohort's paired tests",
                            "duration of the timed success per task (overall: s/atm)",
                            fold=False))
    present = [(r, r.removeprefix("simulation/")) for r in RAW if (reports / r).is_file()]
    if present:
        blocks.append(links([(f"reports/{r}", r) for r, _ in present], "Raw records"))
    return blocks
