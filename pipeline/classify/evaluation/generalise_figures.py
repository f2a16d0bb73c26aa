"""Figures of the generalisation protocol: reliability diagram, real open palms with P(closed)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from pipeline.classify.evaluation.realpalms import real_crop
from pipeline.hands import CropConfig
from study.atomic import atomic_path


def _save(fig: Any, path: Path) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    with atomic_path(path, suffix=".png") as tmp:
        fig.savefig(tmp, dpi=110, bbox_inches="tight", format="png")


def reliability_figure(result: dict[str, Any], path: Path) -> None:
    """Observed closed frequency vs mean P(closed) per bin, one line per model."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(4.2, 4.0))
    ax.plot([0, 1], [0, 1], color="0.6", lw=1, ls="--", label="perfectly calibrated")
    for fam, ev in result["models"].items():
        rel = ev["reliability"]
        pts = [(c, f) for c, f in zip(rel["confidence"], rel["frequency"], strict=True)
               if c is not None]
        if pts:
            c, f = np.array(pts).T
            ax.plot(c, f, marker="o", label=f"{fam.upper()} (ECE {rel['ece']:.3f})")
    ax.set_xlabel("P(closed), bin mean")
    ax.set_ylabel("observed fraction closed")
    ax.set_title("Unseen people, teleoperation poses")
    ax.legend(fontsize=8)
    _save(fig, path)
    plt.close(fig)


def real_palms_figure(result: dict[str, Any], frames: list[Any], crop_cfg: CropConfig,
                      path: Path) -> None:
    """The crops of the real SR305 open palms, titled with each model's P(closed)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    cols = 10
    rows = int(np.ceil(len(frames) / cols))
    fig, axes = plt.subplots(rows, cols, figsize=(cols * 1.25, rows * 1.55))
    probs = {fam: {x["name"]: x["p_closed"] for x in ev["real_palms"]["frames"]}
             for fam, ev in result["models"].items() if ev.get("real_palms")}
    for ax in np.ravel(axes):
        ax.axis("off")
    for ax, f in zip(np.ravel(axes), frames, strict=False):
        c = real_crop(f, crop_cfg)
        ax.imshow(c.image, cmap="gray", vmin=0, vmax=1)
        lines = [f.name.split("-")[-1] + ("" if f.has_hand else " (no hand)")]
        for fam, p in probs.items():
            v = p.get(f.name)
            lines.append(f"{fam}: {'-' if v is None else f'{v:.2f}'}")
        ax.set_title("\n".join(lines), fontsize=6)
    fig.suptitle("Real open palms (RealSense SR305), P(closed) of the deployed models",
                 fontsize=9, y=1.03)
    _save(fig, path)
    plt.close(fig)
