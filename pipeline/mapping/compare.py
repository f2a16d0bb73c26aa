"""Measure NA-PM against TPS-PM on the same users: coverage, projection, local gain.

:func:`compare_maps` (``python -m pipeline mapping-compare``) sends a hand grid in the convex
hull of each accepted participant's keyposes through both maps (:func:`compare_one`) and
measures workspace coverage, the fraction of targets projected onto the workspace boundary,
and the Jacobian's singular values (robot m per hand m) at the hull's centre and boundary;
:func:`summarise`, :func:`markdown` and :func:`figure` write the results.

Method: docs/mapping.md, *NA-PM vs TPS-PM*.
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Any, Final

import numpy as np
from scipy.spatial import ConvexHull, Delaunay

from pipeline.arm import mirror_h
from pipeline.mapping.config import CompareConfig, MappingConfig
from pipeline.mapping.mapfile import PoseMap
from pipeline.mapping.qa import hull_samples
from pipeline.robot.workspace import RobotWorkspace
from study.atomic import atomic_path
from study.errors import UserError

if TYPE_CHECKING:
    from matplotlib.axes import Axes

METHODS: Final[tuple[str, ...]] = ("NA-PM", "TPS-PM")
COLUMNS: Final[tuple[str, ...]] = (
    "participant", "method", "workspace_coverage", "projected_fraction",
    "projected_fraction_centre", "projected_fraction_boundary", "projected_fraction_any",
    "mean_projection_m", "sigma_min_centre",
    "sigma_max_centre", "sigma_min_boundary", "sigma_max_boundary",
    "sigma_min_eff_boundary", "n_hand_samples")


def hull_gauge(X: np.ndarray, P: np.ndarray) -> np.ndarray:
    """Gauge of points P (n, 3) w.r.t. the hull of X about X's centroid: 1 on the hull surface,
    0 at the centroid, s for the hull scaled by s."""
    hull = ConvexHull(X)
    c = X.mean(0)
    normals, offsets = hull.equations[:, :3], hull.equations[:, 3]
    return np.max(((P - c) @ normals.T) / -(normals @ c + offsets), axis=1)


def hand_grid(X: np.ndarray, step: float) -> np.ndarray:
    """Regular grid points (n, 3) with spacing ``step`` inside the convex hull of X."""
    lo, hi = X.min(0), X.max(0)
    axes = [np.arange(lo[k], hi[k] + step / 2, step) for k in range(3)]
    G = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 3)
    return G[Delaunay(X).find_simplex(G) >= 0]


def _med(a: np.ndarray) -> float:
    return float(np.median(a)) if len(a) else float("nan")


def compare_one(pm: PoseMap, W: RobotWorkspace, W_cov: RobotWorkspace,
                cfg: CompareConfig) -> list[dict[str, Any]]:
    """Rows (one per method) of measurements for one participant's maps."""
    napm = pm.napm_map()
    X = pm.user_keyposes  # mirrored arm vectors; the maps take raw ones
    raw = (lambda H: mirror_h(H)) if pm.mirror else (lambda H: H)
    rng = np.random.default_rng(cfg.seed)
    H = hull_samples(X, cfg.hand_samples, rng)
    g = hull_gauge(X, H)
    centre, boundary = g <= cfg.centre_fraction, g >= cfg.boundary_fraction
    G = hand_grid(X, cfg.hand_grid_step_m)
    rows = []
    for method in METHODS:
        if method == "TPS-PM":
            T, TG = pm.tps.predict(H), pm.tps.predict(G)
            sv = np.linalg.svd(pm.tps.jacobian(H), compute_uv=False)  # (n, 3) descending
        else:
            T, TG = napm.predict(raw(H)), napm.predict(raw(G))
            sv = np.tile(np.linalg.svd(napm.jacobian(), compute_uv=False), (len(H), 1))
        P, moved = W.project(T)
        dist = np.linalg.norm(P - T, axis=1)
        outside = dist > cfg.projection_tolerance_m
        reached = TG[W_cov.contains(TG)]
        smin_eff = np.where(outside, 0.0, sv[:, -1])
        rows.append({
            "participant": pm.participant, "method": method,
            "workspace_coverage": W_cov.coverage(reached) if len(reached) else 0.0,
            "projected_fraction": float(outside.mean()),
            "projected_fraction_centre": float(outside[centre].mean()),
            "projected_fraction_boundary": float(outside[boundary].mean()),
            "projected_fraction_any": float(moved.mean()),
            "mean_projection_m": float(dist.mean()),
            "sigma_min_centre": _med(sv[centre, -1]), "sigma_max_centre": _med(sv[centre, 0]),
            "sigma_min_boundary": _med(sv[boundary, -1]),
            "sigma_max_boundary": _med(sv[boundary, 0]),
            "sigma_min_eff_boundary": float(smin_eff[boundary].mean()),
            "n_hand_samples": int(len(H)),
        })
    return rows


def summarise(rows: list[dict[str, Any]]) -> dict[str, dict[str, dict[str, float]]]:
    """Per method and measure: mean, sd, min, max over participants."""
    out: dict[str, dict[str, dict[str, float]]] = {}
    for method in METHODS:
        sel = [r for r in rows if r["method"] == method]
        out[method] = {}
        for key in COLUMNS[2:-1]:
            v = np.array([r[key] for r in sel], dtype=float)
            out[method][key] = {"mean": float(np.nanmean(v)), "sd": float(np.nanstd(v, ddof=1))
                                if len(v) > 1 else 0.0, "min": float(np.nanmin(v)),
                                "max": float(np.nanmax(v))}
    return out


_LABELS: Final[dict[str, str]] = {
    "workspace_coverage": "robot workspace reachable (fraction of cells)",
    "projected_fraction": "hand poses needing projection (fraction, > tolerance)",
    "projected_fraction_any": "hand poses with a target outside at all (fraction)",
    "mean_projection_m": "mean projection distance (m)",
    "projected_fraction_boundary": "... of the hand poses near the hull boundary",
    "sigma_min_centre": "min gain, centre (robot m / hand m)",
    "sigma_max_centre": "max gain, centre",
    "sigma_min_boundary": "min gain, boundary (before projection)",
    "sigma_max_boundary": "max gain, boundary",
    "sigma_min_eff_boundary": "mean min gain, boundary (0 where projected)",
}


def markdown(rows: list[dict[str, Any]], summary: dict[str, Any]) -> str:
    """The comparison as Markdown: summary over participants, then one row per participant."""
    n = len({r["participant"] for r in rows})
    lines = [f"# NA-PM vs TPS-PM on the same users ({n} participants)", "",
             "| measure | NA-PM mean (sd) | TPS-PM mean (sd) |", "|---|---|---|"]
    for key, label in _LABELS.items():
        a, b = summary["NA-PM"][key], summary["TPS-PM"][key]
        lines.append(f"| {label} | {a['mean']:.3f} ({a['sd']:.3f}) | "
                     f"{b['mean']:.3f} ({b['sd']:.3f}) |")
    lines += ["", "| participant | method | coverage | projected | projected (boundary) | "
              "gain min/max centre | gain min/max boundary |", "|---|---|---|---|---|---|---|"]
    for r in rows:
        lines.append(f"| {r['participant']} | {r['method']} | {r['workspace_coverage']:.3f} | "
                     f"{r['projected_fraction']:.3f} | {r['projected_fraction_boundary']:.3f} | "
                     f"{r['sigma_min_centre']:.2f} / {r['sigma_max_centre']:.2f} | "
                     f"{r['sigma_min_boundary']:.2f} / {r['sigma_max_boundary']:.2f} |")
    return "\n".join(lines) + "\n"


def figure(rows: list[dict[str, Any]], path: Path) -> Path:
    """Bar/point figure of the comparison (reports/figures/napm_vs_tps.png)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 3, figsize=(12, 3.8))
    colours = {"NA-PM": "#d95f02", "TPS-PM": "#1b9e77"}
    x = np.arange(len(METHODS))

    def panel(ax: Axes, keys: list[str], names: list[str], title: str, ylabel: str) -> None:
        width = 0.8 / len(keys)
        for i, (key, name) in enumerate(zip(keys, names, strict=True)):
            for j, m in enumerate(METHODS):
                v = np.array([r[key] for r in rows if r["method"] == m], dtype=float)
                pos = j + (i - (len(keys) - 1) / 2) * width
                ax.bar(pos, np.nanmean(v), width * 0.9, color=colours[m],
                       alpha=0.45 + 0.5 * (i == 0), edgecolor="k", linewidth=0.5)
                ax.scatter(np.full(len(v), pos), v, s=10, color="k", zorder=3)
                ax.text(pos, 0.01, name, rotation=90, ha="center", va="bottom", fontsize=7)
        ax.set_xticks(x, METHODS)
        ax.set_title(title, fontsize=10)
        ax.set_ylabel(ylabel)

    panel(axes[0], ["workspace_coverage"], [""], "robot workspace reachable",
          "fraction of workspace cells")
    panel(axes[1], ["projected_fraction_centre", "projected_fraction_boundary"],
          ["centre", "boundary"], "hand poses needing projection", "fraction of hand poses")
    panel(axes[2], ["sigma_min_centre", "sigma_min_boundary", "sigma_min_eff_boundary"],
          ["centre", "boundary", "bnd. eff."], "smallest local gain",
          "sigma_min (robot m / hand m)")
    fig.suptitle("NA-PM vs TPS-PM on the same users (dots: participants)", fontsize=11)
    fig.tight_layout()
    with atomic_path(path, suffix=".png") as tmp:
        fig.savefig(tmp, dpi=130, format="png")
    plt.close(fig)
    return path


def compare_maps(maps: list[PoseMap], cfg: MappingConfig) -> list[dict[str, Any]]:
    usable = [pm for pm in maps if pm.qa_accepted and pm.napm]
    if not usable:
        raise UserError("no accepted map with an NA-PM calibration to compare (run calibrate "
                        "on sessions with an arm-stretch prompt)")
    rows: list[dict[str, Any]] = []
    cache: dict[bytes, tuple[RobotWorkspace, RobotWorkspace]] = {}
    for pm in usable:
        key = pm.robot_keyposes.tobytes() + str(pm.extra.get("workspace_shape")).encode()
        if key not in cache:
            shape = str(pm.extra.get("workspace_shape", cfg.workspace_shape))
            cache[key] = (RobotWorkspace(pm.robot_keyposes, shape, cfg.workspace_spacing_m),
                          RobotWorkspace(pm.robot_keyposes, shape, cfg.compare.coverage_voxel_m))
        rows += compare_one(pm, *cache[key], cfg.compare)
    return rows
