"""The deployed hand-state models: a real training budget for the models that teleop uses.

The grid search may be quick (few epochs on a subset of windows: it only ranks
configurations). The models saved to ``dataset/derived/models/{cnn,lrcn}.*`` are the ones the
gripper obeys, so they are trained afterwards with the profile's ``classifier.deploy``
section: a configuration per family (``"selected"`` = the grid's best by the paper's
protocol, ``"paper"`` = the paper's best of Tables 1-2, or an explicit configuration), a
number of epochs over **all** valid labelled windows, and the training augmentation of
:mod:`pipeline.classify.augment`. The two families train one after the other: the paper's
CNN with two torch threads (it costs about four times the LRCN, so side by side in two
one-thread processes the second core idled for most of the step), the LRCN with one, the
only count that gave it the same weights on every run (:data:`TRAIN_THREADS`).

``python -m pipeline grid --paper-exact`` skips this step, so the saved models are the grid's
final models trained exactly as the paper's method (no augmentation).
"""

from __future__ import annotations

import time
from dataclasses import asdict
from pathlib import Path
from typing import Any, Final

import numpy as np
import torch

from pipeline.classify.adapt import training_hand_fill
from pipeline.classify.augment import AugmentConfig, augment_crops, profile_augment
from pipeline.classify.data import HandsData, cell_sets
from pipeline.classify.modelfile import save_model
from pipeline.classify.models import ModelConfig, build_model, config_from_dict, weight_count
from pipeline.classify.records import code_hash
from pipeline.classify.train import TrainConfig, fit, metrics, predict_proba
from pipeline.errors import UserError
from pipeline.profiles import profile_section

#: torch threads of each family's deployed training. Two threads train the paper's CNN to
#: the same weights whatever else loads the machine; for the LRCN they do not (the first
#: epoch's loss moved in the 7th-10th digit between two `make all` runs of one commit, and
#: between runs beside two busy processes, with or without oneDNN, MKL_DYNAMIC=FALSE or
#: MKL_CBWR=AUTO,STRICT), and its unseen-people and simulated figures moved with it. One
#: thread gave the same loss loaded and unloaded, for about 1.3x the time of an epoch.
TRAIN_THREADS: Final[dict[str, int]] = {"cnn": 2, "lrcn": 1}

#: the paper's best configurations (Table 1 row 1, Table 2 row 1)
PAPER_BEST: Final[dict[str, dict[str, Any]]] = {
    "cnn": {"family": "cnn", "kernels": [5, 5], "filters": 32, "dense": [120, 80],
            "dropout": [0.5, 0.5]},
    "lrcn": {"family": "lrcn", "kernels": [3, 3], "filters": 16, "units": 250,
             "dropout": [0.5, 0.5], "n": 15},
}


def deploy_section(profile: str) -> dict[str, Any] | None:
    """The profile's ``classifier.deploy`` section (None when the profile has none)."""
    sec = profile_section(profile, "classifier")
    return sec.get("deploy")


def family_augment(profile: str, family: str) -> AugmentConfig | None:
    """The training augmentation of one family's deployed model: ``classifier.augment``
    with the family's ``classifier.deploy.<family>.augment`` keys over it (None: off, by
    ``deploy.augment`` false or the section's ``enabled`` false)."""
    section = deploy_section(profile) or {}
    if not section.get("augment", True):
        return None
    base = profile_section(profile, "classifier").get("augment")
    if base is None:
        return None
    own = dict((section.get(family) or {}).get("augment") or {})
    return profile_augment({**base, **own})


def resolve(section: dict[str, Any], family: str,
            selected: ModelConfig | None) -> tuple[ModelConfig, TrainConfig, str]:
    """(configuration, training settings, where the configuration came from) of a family."""
    fam = dict(section.get(family) or {})
    unknown = set(fam) - {"config", "train", "augment"}
    if unknown:
        raise UserError(f"classifier.deploy.{family}: unknown keys {sorted(unknown)}; "
                        "expected some of ['augment', 'config', 'train']")
    choice = fam.get("config", "selected")
    if choice == "selected":
        if selected is None:
            raise UserError(f"classifier.deploy.{family}: 'selected' but the grid selected "
                            "no configuration")
        cfg, source = selected, "grid selection"
    elif choice == "paper":
        cfg, source = config_from_dict(PAPER_BEST[family]), "paper's best"
    elif isinstance(choice, dict):
        cfg, source = config_from_dict({"family": family, **choice}), "profile"
    else:
        raise UserError(f"classifier.deploy.{family}.config = {choice!r}; expected "
                        "'selected', 'paper' or a configuration object")
    train = TrainConfig.from_dict({**dict(section.get("train") or {}),
                                   **dict(fam.get("train") or {})})
    return cfg, train, source


def train_deployed(cfg: ModelConfig, train: TrainConfig, aug: AugmentConfig | None,
                   data: HandsData, seed: int, protocol: str = "all", fold: int = 0,
                   test_n: int = 15, threads: int = 1) -> tuple[torch.nn.Module, dict[str, Any]]:
    """Train one deployed model (on everything, or one CV fold) with ``threads`` torch
    threads -> (model, record)."""
    torch.set_num_threads(threads)
    tr, te = cell_sets(data, protocol, fold, cfg.n, test_n)
    torch.manual_seed(seed)
    model = build_model(cfg)
    hook = None
    if aug is not None:
        def hook(crops: np.ndarray, groups: np.ndarray, rng: np.random.Generator) -> np.ndarray:
            return augment_crops(crops, groups, aug, rng)
    t0 = time.perf_counter()
    hist = fit(model, tr, train, seed=seed, augment=hook)
    rec: dict[str, Any] = {"config": cfg.to_dict(), "cid": cfg.cid, "weights": weight_count(cfg),
                           "train": asdict(train), "augment": aug.to_dict() if aug else None,
                           "protocol": protocol, "fold": fold, "threads": threads,
                           "n_train_windows": len(tr),
                           "train_loss": hist["train_loss"],
                           "seconds": round(time.perf_counter() - t0, 2)}
    if len(te):
        rec["metrics"] = metrics(predict_proba(model, te), te.labels)
    return model, rec


def deploy_models(profile: str, data: HandsData, models: Path,
                  selected: dict[str, ModelConfig | None], seed: int) -> dict[str, Any]:
    """Train and save the deployed model of every family in ``classifier.deploy``, one
    family after the other, each with its :data:`TRAIN_THREADS` torch threads (the same
    weights on every run).

    Returns {family: record} (also stored in each model's JSON under ``"deploy"``).
    """
    section = deploy_section(profile)
    if not section:
        return {}
    fams = [f for f in ("cnn", "lrcn") if f in section]
    # the one-thread family first: the grid command renders the generalisation sets on the
    # other core meanwhile (generalise.rendering_in_background)
    fams.sort(key=lambda f: TRAIN_THREADS[f])
    tasks = []
    for f in fams:
        cfg, train, source = resolve(section, f, selected.get(f))
        tasks.append(((cfg, train, family_augment(profile, f), data, seed), source))
    before = torch.get_num_threads()
    try:
        results = [train_deployed(*args, threads=TRAIN_THREADS[f])
                   for f, (args, _) in zip(fams, tasks, strict=True)]
    finally:
        torch.set_num_threads(before)
    out = {}
    code = code_hash()
    for f, (_, source), (model, rec) in sorted(zip(fams, tasks, results, strict=True)):
        rec["source"] = source
        save_model(model, models / f, {"deploy": rec, "dataset_hash": data.hash,
                                       "code_hash": code, "profile": profile,
                                       "crop": data.crop, "hand_fill": training_hand_fill(data)})
        out[f] = rec
    return out


def deploy_cli_step(profile: str, data: HandsData, models: Path, tables: Path,
                    summary: dict[str, Any], seed: int) -> None:
    """After the grid: train the deployed models, write ``<tables>/deployed_models.json``."""
    from pipeline.atomic import write_json

    selected = {f: config_from_dict({k: v for k, v in d.items() if k != "cid"})
                for f, d in summary["selected"].items() if d}
    recs = deploy_models(profile, data, models, selected, seed)
    # a declared output of the grid: written on every run, empty when nothing was deployed
    write_json(tables / "deployed_models.json", {"profile": profile, "dataset_hash": data.hash,
                                                 "models": recs or {}})
    if recs:
        for f, r in recs.items():
            avg = r["train"].get("average_epochs", 0)
            print(f"deployed {f}: {r['cid']} ({r['source']}), {r['train']['epochs']} epochs of "
                  f"{r['n_train_windows']} windows"
                  + (f" (weights averaged over the last {avg})" if avg else "")
                  + ", augmentation "
                  f"{'on' if r['augment'] else 'off'}, {r['seconds']:.0f} s")


def generalisation_cli_step(profile: str, data: HandsData, models: Path, tables: Path,
                            sets: dict[str, Any] | None = None) -> None:
    """After the models: the generalisation protocol (profile ``classifier.generalisation``)
    on its rendered ``sets`` (None: rendered here)."""
    from pipeline.classify.generalise import run_generalisation

    res = run_generalisation(profile, data, models, tables, tables.parent / "figures", sets)
    if res is None:
        return
    for f, ev in res["models"].items():
        u = ev["unseen"]
        real = ev.get("real_palms")
        print(f"generalisation {f}: unseen people {u['acc_mean']:.1f}% (worst "
              f"{u['worst_person']} {u['acc_min']:.1f}%), cross-sensor "
              f"{ev['cross_sensor_acc']:.1f}%, ECE {ev['reliability']['ece']:.3f}"
              + (f", real open palms {real['read_open']}/{real['hand_frames']} open"
                 if real else ""))
