"""Which LRCN augmentation holds on real hands: whole-window transforms, and re-timed windows.

The deployed LRCN reads real closed hands worse than the CNN whose frozen conv layers it
starts from: its LSTM head learns the synthetic sensor's frame-to-frame texture. On each of
the paper's two episode folds this benchmark trains the deployed CNN once (its features) and
then the deployed LRCN recipe under each augmentation of :data:`VARIANTS` (on the CNN's
frozen conv layers, or trained on from them end to end: :data:`END_TO_END`), and scores every
LRCN on the other fold (all frames, and frames at least 3 from a change of label) and on
every real set present (:mod:`pipeline.classify.evaluation.realsets`: closed still, closed in
sequence, open). The two folds run side by side on one torch thread each.

Writes ``bench/results/lrcn_temporal.json``.
"""

from __future__ import annotations

import argparse
import time
from concurrent.futures import ProcessPoolExecutor
from dataclasses import replace
from pathlib import Path
from typing import Any, Final

import numpy as np

from pipeline.classify.deployed.train import deploy_section, family_augment, resolve, train_deployed
from pipeline.classify.evaluation.generalise import protocol_settings
from pipeline.classify.evaluation.realsets import read_real_sets, score_real_sets
from pipeline.classify.model.augment import AugmentConfig
from pipeline.classify.model.data import cell_sets, load_hands
from pipeline.classify.model.train import predict_proba
from pipeline.profiles import profile_section
from pipeline.windows import label_change_distance
from study.atomic import write_json

#: name -> temporal keys over the profile's LRCN whole-window augmentation (None: none at all)
VARIANTS: Final[dict[str, dict[str, float] | None]] = {
    "plain": None,
    "whole_window": {},
    "still": {"still_window": 0.25},
    "retimed": {"frame_repeat": 0.15, "slow_rate": 0.5},
    "temporal": {"still_window": 0.25, "frame_repeat": 0.15, "slow_rate": 0.5},
    "temporal_end_to_end": {"still_window": 0.25, "frame_repeat": 0.15, "slow_rate": 0.5},
}
#: variants whose conv layers train on from the CNN's instead of staying frozen
END_TO_END: Final[frozenset[str]] = frozenset({"temporal_end_to_end"})
TEMPORAL_OFF: Final[dict[str, float]] = {"still_window": 0.0, "frame_repeat": 0.0,
                                          "slow_rate": 1.0}
#: frames at least this far from a change of label are the ones a better model can win
FAR: Final[int] = 3


def variant_augment(profile: str, name: str) -> AugmentConfig | None:
    """The profile's LRCN augmentation with its temporal keys set by the variant alone."""
    base = family_augment(profile, "lrcn")
    keys = VARIANTS[name]
    if keys is None or base is None:
        return None
    return replace(base, **{**TEMPORAL_OFF, **keys})


def _fold_job(args: tuple[str, Path, int, int, list[str]]) -> dict[str, dict[str, Any]]:
    """The deployed CNN and the LRCN variants ``names`` on one episode fold -> per variant its
    held-out accuracy (all frames, far from a change) and real-set figures."""
    profile, hands, seed, fold, names = args
    data = load_hands(hands)
    section = deploy_section(profile) or {}
    _, tcfg, _ = protocol_settings(profile)
    sets = read_real_sets()
    distance = label_change_distance(data.index)
    cnn_cfg, cnn_train, _ = resolve(section, "cnn", None)
    t0 = time.perf_counter()
    cnn, _ = train_deployed(cnn_cfg, cnn_train, family_augment(profile, "cnn"), data, seed,
                            "episode", fold, threads=1)
    out: dict[str, dict[str, Any]] = {"cnn": _scores(cnn, data, fold, distance, sets, tcfg.crop)}
    out["cnn"]["seconds"] = round(time.perf_counter() - t0, 1)
    cfg, train, _ = resolve(section, "lrcn", None)
    for name in names:
        t0 = time.perf_counter()
        model, _ = train_deployed(cfg, train, variant_augment(profile, name), data, seed,
                                  "episode", fold, threads=1, features=cnn.features,
                                  freeze=name not in END_TO_END)
        out[name] = _scores(model, data, fold, distance, sets, tcfg.crop)
        out[name]["seconds"] = round(time.perf_counter() - t0, 1)
    return out


def _scores(model: Any, data: Any, fold: int, distance: np.ndarray,
            sets: dict[str, Any], crop: Any) -> dict[str, Any]:
    _, test = cell_sets(data, "episode", fold, model.config.n, 15)
    wrong = (predict_proba(model, test) > 0.5) != test.labels.astype(bool)
    far = distance[test.rows[:, -1]] >= FAR  # a window's last row is its labelled frame
    return {"accuracy": 100.0 * float(1.0 - wrong.mean()),
            "accuracy_far": 100.0 * float(1.0 - wrong[far].mean()),
            "real_sets": score_real_sets(model, sets, crop) if sets else {}}


def lrcn_temporal(profile: str, hands: Path, names: list[str]) -> dict[str, Any]:
    """Both folds of the deployed CNN and every variant of ``names`` -> per model the mean
    and per-fold figures."""
    seed = int(profile_section(profile, "classifier").get("seed", 0))
    with ProcessPoolExecutor(max_workers=2) as pool:
        folds = list(pool.map(_fold_job, [(profile, hands, seed, f, names) for f in (0, 1)]))
    out: dict[str, Any] = {}
    for name in ["cnn", *names]:
        mine = [fold[name] for fold in folds]
        real: dict[str, dict[str, float | None]] = {}
        for s in mine[0]["real_sets"]:
            real[s] = {}
            for key, v in mine[0]["real_sets"][s].items():
                vals = [m["real_sets"][s][key] for m in mine]
                if isinstance(v, float) or v is None:
                    real[s][key] = (None if any(x is None for x in vals)
                                    else float(np.mean(vals)))
        out[name] = {"augment": VARIANTS.get(name, "deployed CNN recipe"),
                     "accuracy": float(np.mean([m["accuracy"] for m in mine])),
                     "accuracy_far": float(np.mean([m["accuracy_far"] for m in mine])),
                     "fold_accuracy": [m["accuracy"] for m in mine],
                     "real_sets": real, "seconds": [m["seconds"] for m in mine]}
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--hands", type=Path, default=Path("dataset/derived/hands"))
    ap.add_argument("--profile", default="quick")
    ap.add_argument("--variant", action="append", choices=list(VARIANTS),
                    help="an LRCN augmentation to train (repeatable; default all)")
    ap.add_argument("--out", type=Path, default=Path("bench/results/lrcn_temporal.json"))
    args = ap.parse_args()
    t0 = time.perf_counter()
    result = {"profile": args.profile, "far_frames": FAR,
              "models": lrcn_temporal(args.profile, args.hands, args.variant or list(VARIANTS)),
              "seconds": round(time.perf_counter() - t0, 1)}
    write_json(args.out, result)
    for name, r in result["models"].items():
        real = "; ".join(f"{s} " + ", ".join(f"{k.removeprefix('real_')} {v:.1f}"
                                            for k, v in f.items() if v is not None)
                         for s, f in r["real_sets"].items())
        print(f"{name}: CV {r['accuracy']:.2f} % (far {r['accuracy_far']:.2f} %); {real}")


if __name__ == "__main__":
    main()
