"""The project's own classifier, pose maps and workspace, loaded and checked for the loop.

Everything that would make the loop silently wrong is refused here with one line:
a classifier whose window length or crop does not match the loop's configuration, a map
whose calibration QA rejected it (unless forced), a map without the requested NA-PM.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from pipeline.errors import UserError
from pipeline.teleop.config import TeleopConfig
from pipeline.teleop.loop import ArmMapping
from pipeline.teleop.workspace import GridClamp

MAPPINGS = ("tps", "napm")


def check_classifier(meta: dict[str, Any], n: int, cfg: TeleopConfig, where: str) -> None:
    """Refuse a model whose window or crop differs from the loop's (see the module doc).

    meta: the model's JSON side; n: its window length (frames).
    """
    from pipeline.classify.models import CROP

    if cfg.window is not None and n != cfg.window:
        raise UserError(f"{where}: classifier window is n = {n} frames, but the teleop "
                        f"configuration requires n = {cfg.window}; expected a model trained on "
                        f"{cfg.window}-frame windows (or set teleop.window to null)")
    if cfg.crop.size != CROP:
        raise UserError(f"{where}: classifier reads {CROP}x{CROP} crops, but the teleop "
                        f"configuration cuts {cfg.crop.size}x{cfg.crop.size}; expected "
                        f"teleop.crop.size = {CROP}")
    trained = meta.get("crop")  # crop configuration of the training crops, when recorded
    if isinstance(trained, dict):
        mine = cfg.crop.to_dict()
        diff = {k: (trained[k], mine[k]) for k in mine if k in trained and trained[k] != mine[k]}
        if diff:
            what = ", ".join(f"{k} {a!r} (model) vs {b!r} (teleop)" for k, (a, b) in diff.items())
            raise UserError(f"{where}: classifier was trained on crops cut differently: {what}; "
                            "expected the same crop configuration as the training data")


def load_classifier(path: str | os.PathLike[str], cfg: TeleopConfig,
                    device: str | None = None) -> Any:
    """A :class:`pipeline.classify.StreamingClassifier` for the model at ``path``, checked."""
    import torch

    from pipeline.classify import StreamingClassifier, load_model
    from pipeline.classify.modelfile import read_meta

    torch.set_num_threads(cfg.torch_threads)
    meta = read_meta(path)
    model = load_model(path, device=device)
    check_classifier(meta, int(model.config.n), cfg, str(path))
    return StreamingClassifier(model)


@dataclass
class LoadedMap:
    """What the loop needs from a map file."""

    mapping: ArmMapping
    workspace: GridClamp
    participant: str
    hand: str
    qa_accepted: bool
    qa_reasons: list[str]


def load_mapping(path: str | os.PathLike[str], which: str, force: bool = False,
                 profile: str = "quick") -> LoadedMap:
    """TPS-PM (``which="tps"``) or NA-PM (``"napm"``) of the map file at ``path``.

    A map whose QA rejected it is refused unless ``force``. The workspace for clamping is the
    one bounded by the map's robot keyposes, of the shape stored with the map (else the
    profile's ``mapping.workspace_shape``) and the profile's grid step.
    """
    from pipeline.mapping.config import load_config
    from pipeline.mapping.mapfile import load_map

    if which not in MAPPINGS:
        raise UserError(f"unknown mapping {which!r}: expected one of {', '.join(MAPPINGS)}")
    path = Path(path)
    pm = load_map(path)
    reasons = [str(r.get("message", r)) if isinstance(r, dict) else str(r)
               for r in pm.qa.get("reasons", [])]
    if not pm.qa_accepted and not force:
        why = "; ".join(reasons[:3]) or "no reason recorded"
        raise UserError(f"{path}: calibration QA rejected this map ({why}); expected an "
                        "accepted map: recalibrate, or pass --force to drive with it anyway")
    mapping: ArmMapping = pm if which == "tps" else pm.napm_map()
    mcfg = load_config(profile)
    shape = str(pm.extra.get("workspace_shape", mcfg.workspace_shape))  # as the map was fitted
    ws = robot_workspace(pm.robot_keyposes, shape, mcfg.workspace_spacing_m)
    return LoadedMap(mapping, GridClamp(ws), pm.participant, pm.hand_joint, pm.qa_accepted,
                     reasons)


def robot_workspace(keyposes: np.ndarray, shape: str, spacing: float) -> Any:
    """The RobotWorkspace bounded by ``keyposes``; the default keyposes' is built once."""
    from pipeline.robot.keyposes import default_robot_keyposes
    from pipeline.robot.workspace import RobotWorkspace, default_workspace

    if np.array_equal(keyposes, default_robot_keyposes()):
        return default_workspace(shape, spacing)
    return RobotWorkspace(keyposes, shape=shape, spacing=spacing)
