# ---
# jupyter:
#   jupytext:
#     formats: py:percent
#     text_representation:
#       extension: .py
#       format_name: percent
#   kernelspec:
#     display_name: Python 3
#     language: python
#     name: python3
# ---

# %% [markdown]
# # User study analysis
#
# The paper's user study (section 7.2-7.3): five participants, five pick-and-place tasks,
# each with the naive affine pose mapping (NA-PM) first and the thin-plate-spline mapping
# (TPS-PM) second, at most three attempts per task. This notebook walks through the
# analysis that `python -m analysis stats` writes to `reports/stats/`, reading the
# participant folders directly where it shows how a number comes about.
#
# Executed by `make` into `reports/notebooks/study_analysis.html`.

# %%
import json
from pathlib import Path

import pandas as pd
from IPython.display import Image, display
from scipy import stats as sps


def repo_root() -> Path:
    """The folder holding analysis/ (the notebook may run from notebooks/ or elsewhere)."""
    here = Path.cwd().resolve()
    for p in (here, *here.parents):
        if (p / "analysis" / "__init__.py").is_file():
            return p
    raise RuntimeError("run this notebook inside the project")


ROOT = repo_root()
STATS = ROOT / "reports" / "stats"
FIGURES = ROOT / "reports" / "figures"

from analysis import schema  # noqa: E402
from analysis.participants import load_root, trials_frame  # noqa: E402
from analysis.stats import load_reference, outcomes  # noqa: E402
from analysis.tables import paper_layout  # noqa: E402

pd.set_option("display.width", 160)

# %% [markdown]
# ## The data: Table 4 as participant folders
#
# Each `dataset/participants/p<k>/trials.csv` has one row per attempt; an "F" of Table 4
# is a failed (untimed) attempt before the timed success.

# %%
recorded = load_root(ROOT / "dataset" / "participants", source=("real", "example"))
real = [p for p in recorded if p.info.source == "real"]  # an added example is not pooled
trials = trials_frame(real)
print(f"{len(real)} real participants, {len(trials)} attempts, "
      f"{(trials['outcome'] == 'fail').sum()} failed")
trials.head(12)

# %%
out = outcomes(trials)
paper_layout(out)

# %% [markdown]
# ## Which t-test gives the paper's p = 0.899?
#
# The paper reports "a two-sample T-test over both classes, for the mean/atomics
# variable, assuming that classes were independent". The Table 4 row printed as "mean" is
# the *median* of the five participants, and the "mean/atm" row is that median divided by
# the task's minimum number of atomic movements. Student's pooled-variance t-test between
# the five NA-PM and the five TPS-PM values of that row (unrounded) gives the paper's p:

# %%
ref = load_reference()
paper_ids = ref["table4"]["participants"]
sub = out[out["participant"].isin(paper_ids)]
per_task = sub.groupby(["mapping", "task"])["per_atm"].median().unstack("task")
print(per_task.round(4))
r = sps.ttest_ind(per_task.loc["NA-PM"], per_task.loc["TPS-PM"], equal_var=True)
print(f"t = {r.statistic:.4f}, dof = {r.df:.0f}, p = {r.pvalue:.5f}  (paper: {ref['ttest']['p']})")

# %% [markdown]
# The same test on the *means* per atomic movement, or on the 25 per-participant values,
# gives very different p values; the stats stage tries every reading:

# %%
paper = json.loads((STATS / "paper.json").read_text())
pd.DataFrame(paper["ttest_candidates"])[["quantity", "test", "t", "dof", "p",
                                         "reproduces_paper"]].round(4)

# %% [markdown]
# ## Table 4's summary rows, recomputed

# %%
for row, v in paper["table4_rows"].items():
    print(f"{row:9s} {v['verdict']}")

# %% [markdown]
# ## The within-subject analysis
#
# Every participant used both mappings, so the natural test is paired. Differences are
# TPS-PM minus NA-PM; Holm corrects across the five tasks.

# %%
paired = json.loads((STATS / "paired.json").read_text())["real"]
rows = []
for r in paired["tasks"] + [dict(paired["overall"], task="overall")]:
    rows.append({"task": r["task"], "n": r["n"], "mean diff": r["mean_diff"],
                 "t": r["ttest"]["t"], "p": r["ttest"]["p"],
                 "p Holm": r["ttest"].get("p_holm"), "Wilcoxon p": r["wilcoxon"]["p"],
                 "d_z": r["effect"]["dz"], "d_z CI": r["effect"]["dz_ci"], "BF10": r["bf10"]})
pd.DataFrame(rows).round(3)

# %%
paired["power"]

# %% [markdown]
# ## Likert answers
#
# The paper shows Q1 (smoothness) and Q2 (difficulty near the workspace boundary) only as
# boxplots, without the answers, so the real cohort has none here.

# %%
likert = json.loads((STATS / "likert.json").read_text())
{source: v.get("reason", v.get("status")) for source, v in likert.items()}

# %% [markdown]
# ## Figures

# %%
manifest = json.loads((FIGURES / "study_figures.json").read_text())
for f in manifest["figures"]:
    print(f"{f['kind']} ({f['source']}): {f['caption']}")
    display(Image(filename=str(FIGURES / f["path"])))

# %% [markdown]
# ## Simulated cohort
#
# Simulated participants (same folder schema, source "simulated") are analysed separately.

# %%
summary = json.loads((STATS / "summary.json").read_text())
sim = summary["simulated"]
if sim["status"] == "ok":
    display(pd.DataFrame(sim["rows"]).round(2))
else:
    print(sim["reason"])
print("mappings:", ", ".join(schema.MAPPINGS))
