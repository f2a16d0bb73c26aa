"""Configuration of the simulation stage: one dataclass tree, read from a profile's ``simulate``."""

from __future__ import annotations

import dataclasses
import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Final

from pipeline.errors import UserError
from pipeline.profiles import build_config, profile_section
from pipeline.simulate.fit import FitConfig
from pipeline.simulate.likert import LikertConfig
from pipeline.simulate.trial import TrialConfig
from pipeline.simulate.world import PhysicsConfig


@dataclass(frozen=True)
class SimulateConfig:
    """The simulated study: cohort, hand banks, practice, power analysis."""

    n_participants: int = 12  # default cohort (sim01..)
    seed: int = 0  # people seed: sample_people(n, seed, prefix="sim"); trials are seeded too
    noise_scale: float = 1.0  # multiplies every motor, perceptual and tracker noise
    hand_source: str = "classifier"  # "classifier" (recorded bank replay) or "ideal"
    bank_frames: int = 450  # frames of each participant's recorded hand bank (15 s)
    hand_calibration: bool = True  # per-user hand calibration (pipeline.classify.adapt): the
    #                                gripper threshold fitted to the participant's hand prompts
    playground_s: float = 120.0  # free practice before each mapping's first task (§7.2)
    novelty_plan: float = 0.6  # extra planning time on the first tasks (x plan_s) ...
    familiarity_tasks: float = 3.0  # ... decaying with this many tasks done (e-folding)
    power_pool: int = 24  # participants simulated for the power analysis (cohort included)
    power_n: tuple[int, ...] = (4, 6, 8, 10, 12, 16, 20, 24, 32, 40)  # cohort sizes tested
    power_reps: int = 2000  # resampled studies per cohort size
    alpha: float = 0.05  # two-sided level of the paired test
    target_power: float = 0.80  # the power the sample-size answer is for
    compare_ideal: bool = True  # also run the power pool with an ideal hand-state reader, to
    #                             separate the mappings' effect from the classifier's
    jobs: int = 2  # parallel worker processes
    trial: TrialConfig = field(default_factory=TrialConfig)
    physics: PhysicsConfig = field(default_factory=PhysicsConfig)
    likert: LikertConfig = field(default_factory=LikertConfig)
    fit: FitConfig = field(default_factory=FitConfig)  # `simulate fit` (pipeline/simulate/fit.py)

    def __post_init__(self) -> None:
        if self.n_participants < 1 or self.power_pool < 2 or self.bank_frames < 150:
            raise UserError("simulate: n_participants >= 1, power_pool >= 2 and bank_frames >= "
                            f"150 expected, got {self.n_participants}, {self.power_pool}, "
                            f"{self.bank_frames}")
        if self.hand_source not in ("classifier", "ideal"):
            raise UserError(f"simulate.hand_source = {self.hand_source!r}; expected "
                            "'classifier' or 'ideal'")
        if not 0 < self.alpha < 1 or not 0 < self.target_power < 1:
            raise UserError("simulate: alpha and target_power must lie in (0, 1)")

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)


def config_from_dict(data: dict[str, Any], where: str = "simulate") -> SimulateConfig:
    """A :class:`SimulateConfig` from a (partial) dict; absent settings keep their defaults."""
    return build_config(SimulateConfig, data, where)


def load_config(profile: str) -> SimulateConfig:
    """The ``simulate`` section of a profile."""
    return config_from_dict(profile_section(profile, "simulate"), f"profile {profile!r} simulate")


#: the cohort run's record, written last by ``simulate cohort`` (pipeline.simulate.cohort)
COHORT_FILE: Final[str] = "cohort.json"


def read_cohort_record(folder: Path, cfg: SimulateConfig, hand_source: str | None = None
                       ) -> tuple[dict[str, Any], SimulateConfig]:
    """The cohort record of ``folder`` and ``cfg`` with the cohort's seed and hand source.

    The one reader for the commands that extend or analyse a cohort (``simulate pool``,
    ``analysis power``); ``hand_source`` (a command's option) must match the cohort's.
    """
    path = folder / COHORT_FILE
    if not path.is_file():
        raise UserError(f"{path}: no simulated cohort (run `python -m pipeline simulate "
                        "cohort` first)")
    cohort = json.loads(path.read_text(encoding="utf-8"))
    source = str(cohort.get("config", {}).get("hand_source", cfg.hand_source))
    if hand_source is not None and hand_source != source:
        raise UserError(f"--hand-source {hand_source}: the cohort in {folder} was simulated "
                        f"with {source!r}; the pool and its analysis must use the same")
    return cohort, dataclasses.replace(cfg, seed=int(cohort["seed"]), hand_source=source)
