"""Signal conditioning of the live loop: a One-Euro filter on the hand position.

:class:`OneEuroFilter` (Casiez, Roussel & Vogel, CHI 2012) filters each coordinate with Te
from the frame stamps; :class:`OneEuroConfig` holds its settings. The gripper state machine
on P(closed) is :mod:`pipeline.gripper_command`.

Method: docs/teleop.md, *Stages* ("filter").
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from typing import Annotated, Final

from annotated_types import Interval

from study.errors import UserError

_TWO_PI: Final[float] = 2.0 * math.pi

# ranges of the settings, checked when read from a profile (pipeline.profiles)
Hertz = Annotated[float, Interval(gt=0.0, le=1000.0)]


@dataclass(frozen=True)
class OneEuroConfig:
    """Parameters of the One-Euro filter (Casiez et al. 2012); units for a signal in metres."""

    min_cutoff_hz: Hertz = 0.5  # cutoff at rest: lower = less jitter when still, more lag
    beta: Annotated[float, Interval(ge=0.0, le=1e4)] = 4.0  # cutoff gain per m/s of speed:
    #                                                        higher = less lag when moving
    d_cutoff_hz: Hertz = 1.0  # cutoff of the speed estimate (the paper's recommended 1 Hz)

    def __post_init__(self) -> None:
        for name in ("min_cutoff_hz", "d_cutoff_hz"):
            v = getattr(self, name)
            if not (isinstance(v, int | float) and math.isfinite(v) and v > 0):
                raise UserError(f"One-Euro filter: {name} = {v!r}; expected a positive number "
                                "of hertz")
        if not (isinstance(self.beta, int | float) and math.isfinite(self.beta)
                and self.beta >= 0):
            raise UserError(f"One-Euro filter: beta = {self.beta!r}; expected a number >= 0")

    def to_dict(self) -> dict[str, float]:
        return asdict(self)


def smoothing_factor(cutoff_hz: float, te_s: float) -> float:
    """alpha = 1 / (1 + tau / Te) with tau = 1 / (2 pi fc) (Casiez et al. 2012, Eq. 2)."""
    return 1.0 / (1.0 + 1.0 / (_TWO_PI * cutoff_hz * te_s))


class OneEuroFilter:
    """One-Euro filter of a fixed-length vector signal (e.g. a hand position (3,), metres).

    An exponential low-pass whose cutoff rises with the (itself low-passed) speed, so a still
    hand is smoothed hard and a moving one followed with little lag; per coordinate, with Te
    from the frame stamps (dropped frames included)::

        alpha(fc, Te) = 1 / (1 + tau / Te),   tau = 1 / (2 pi fc),   a_d = alpha(d_cutoff)
        dx_hat_i = a_d * (x_i - x_hat_{i-1}) / Te + (1 - a_d) * dx_hat_{i-1}
        fc_i     = min_cutoff + beta * |dx_hat_i|
        x_hat_i  = alpha(fc_i) * x_i + (1 - alpha(fc_i)) * x_hat_{i-1}

    About 20 float operations per frame in plain Python: numpy's per-call overhead on
    3-vectors would cost more than the arithmetic.

    Examples
    --------
    >>> f = OneEuroFilter(OneEuroConfig(min_cutoff_hz=1.0, beta=0.0))
    >>> f(0, (0.0, 0.0, 0.0))
    (0.0, 0.0, 0.0)
    >>> round(f(33_333_333, (1.0, 1.0, 1.0))[0], 4)  # alpha(1 Hz, 1/30 s)
    0.1732
    """

    def __init__(self, cfg: OneEuroConfig = OneEuroConfig()) -> None:
        self.cfg = cfg
        self.reset()

    def reset(self) -> None:
        """Forget the state; the next sample passes through unfiltered."""
        self._x: list[float] | None = None
        self._dx: list[float] = []
        self._t_ns = 0

    def __call__(self, t_ns: int, x: tuple[float, ...] | list[float]) -> tuple[float, ...]:
        """Filtered value of sample ``x`` taken at ``t_ns`` (nanoseconds, increasing)."""
        if self._x is None or t_ns <= self._t_ns:
            # first sample, or a non-increasing stamp (no rate can be estimated): restart
            self._x = [float(v) for v in x]
            self._dx = [0.0] * len(self._x)
            self._t_ns = t_ns
            return tuple(self._x)
        cfg = self.cfg
        te = (t_ns - self._t_ns) * 1e-9
        self._t_ns = t_ns
        a_d = smoothing_factor(cfg.d_cutoff_hz, te)
        xs, dxs = self._x, self._dx
        for i, v in enumerate(x):
            dx = a_d * (v - xs[i]) / te + (1.0 - a_d) * dxs[i]
            dxs[i] = dx
            a = smoothing_factor(cfg.min_cutoff_hz + cfg.beta * abs(dx), te)
            xs[i] = a * v + (1.0 - a) * xs[i]
        return tuple(xs)
