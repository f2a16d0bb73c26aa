"""How often the leave-one-task-out hit rule passes a model that is right.

A cell hits when the paper's 5-person median lies inside the model's 95 % interval of a
5-person median and that interval is no wider than a 5-person median's at the paper's own
spread (:func:`pipeline.simulate.loto.difference_half_width`). The allowed width is
estimated from the paper's five people, so a model equal to the truth meets it only when
those five happen to spread at least as much as the population: for normal people and an
exact interval, with probability P(χ²₄ ≥ 4) ≈ 0.41. A model whose people are more alike
than the truth's passes more often. This module measures the rule on a known truth, by
Monte Carlo: truth N(0, 1) (the rule is invariant to location and scale), the paper a
sample of n, the model either exact or a pool of ``pool`` people from the same truth whose
interval is the percentile interval of medians of n resampled from it, as
:func:`pipeline.simulate.loto.paired_cohorts` computes it. Beside it, the same rule with
the allowed width's upper 95 % confidence bound (:func:`allowed_upper`), which a correct
exact model meets in about 92 % of cells.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from pipeline.simulate.fit import COHORT_N, order_stat_quantiles


def correct_model_rates(pool: int | None, n: int = COHORT_N, level: float = 0.95,
                        reps: int = 2000, cohorts: int = 1000, seed: int = 0
                        ) -> dict[str, float]:
    """Fractions of ``reps`` paper cohorts in which a correct model's interval holds the
    paper's median (``inside``), is no wider than allowed (``width``), and both (``hit``).

    ``pool`` None: the model's interval is exact (the order-statistic law of the median
    of n); otherwise a pool of ``pool`` people from the truth, resampled ``cohorts`` times.
    """
    rng = np.random.default_rng(seed)
    q_lo, q_hi = order_stat_quantiles(n, level)
    paper = rng.standard_normal((reps, n))
    p_med = np.median(paper, axis=1)
    # (reps,) loto.difference_half_width of each paper cohort, vectorised
    allowed = paper.std(axis=1, ddof=1) * (q_hi - q_lo) / 2
    if pool is None:
        lo, hi = np.full(reps, q_lo), np.full(reps, q_hi)
    else:
        lo, hi = np.empty(reps), np.empty(reps)
        tail = 100 * (1 - level) / 2
        for r in range(reps):  # one pool per paper cohort: (cohorts, n) resamples each
            people = rng.standard_normal(pool)
            med = np.median(people[rng.integers(0, pool, (cohorts, n))], axis=1)
            lo[r], hi[r] = np.percentile(med, [tail, 100 - tail])
    inside = (lo <= p_med) & (p_med <= hi)
    width = (hi - lo) / 2 <= allowed
    width_ci = (hi - lo) / 2 <= allowed_upper(1.0, n, level) * allowed
    return {"inside": float(inside.mean()), "width": float(width.mean()),
            "hit": float((inside & width).mean()),
            "hit_width_ci": float((inside & width_ci).mean())}


def allowed_upper(half_width: float, n: int = COHORT_N, level: float = 0.95) -> float:
    """The upper ``level`` confidence bound of the allowed half-width: the paper's SD of n
    values bounded above by its χ² interval, s·sqrt((n - 1) / χ²_{(1-level)/2, n-1})
    (2.87 times for n = 5). A correct model's interval is no wider than it with
    probability (1 + level) / 2."""
    from scipy.stats import chi2

    return float(half_width * np.sqrt((n - 1) / chi2.ppf((1 - level) / 2, n - 1)))


def at_least(k: int, cells: int, rate: float) -> float:
    """P(at least ``k`` hits of ``cells`` independent cells, each hitting with ``rate``)."""
    from scipy.stats import binom

    return float(binom.sf(k - 1, cells, rate))


def rule_power(pool: int, target: int = 4, cells: int = 5, seed: int = 0) -> dict[str, Any]:
    """What the rule gives a correct model: per-cell rates for the fit's pool size and for
    an exact interval, and the chance of meeting ``target`` of ``cells`` hits."""
    out: dict[str, Any] = {"pool": pool, "target": target, "cells": cells}
    for name, size in (("pool_model", pool), ("exact_model", None)):
        rates = correct_model_rates(size, seed=seed)
        out[name] = {**rates, "target_chance": at_least(target, cells, rates["hit"]),
                     "target_chance_width_ci": at_least(target, cells, rates["hit_width_ci"])}
    return out
