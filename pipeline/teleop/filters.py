"""Signal conditioning of the live loop: a One-Euro filter on the hand position and a gripper
state machine (hysteresis + debounce) on the classifier's P(closed).

One-Euro filter (Casiez, Roussel & Vogel, "1 Euro Filter: A Simple Speed-based Low-pass
Filter for Noisy Input in Interactive Systems", CHI 2012): an exponential low-pass whose
cutoff rises with the (itself low-passed) speed of the signal, so a still hand is smoothed
hard (little jitter) and a moving hand is followed with little lag::

    alpha(fc, Te) = 1 / (1 + tau / Te),   tau = 1 / (2 pi fc)
    dx_hat_i  = alpha(d_cutoff) * (x_i - x_hat_{i-1}) / Te + (1 - alpha(d_cutoff)) * dx_hat_{i-1}
    fc_i      = min_cutoff + beta * |dx_hat_i|
    x_hat_i   = alpha(fc_i) * x_i + (1 - alpha(fc_i)) * x_hat_{i-1}

Each coordinate is filtered on its own, as in the paper's reference implementation. Te is
taken from the frame timestamps, so dropped frames are handled. The filter is about 20
float operations per frame in plain Python: numpy's per-call overhead on 3-vectors would
cost more than the arithmetic.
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
Probability = Annotated[float, Interval(ge=0.0, le=1.0)]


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


# ----------------------------------------------------------------------------- gripper

@dataclass(frozen=True)
class GripperConfig:
    """Gripper state machine: a low-pass on P(closed), hysteresis thresholds, a debounce."""

    close_above: Probability = 0.7  # P(closed) at or above which the hand reads as closed
    open_below: Probability = 0.3  # P(closed) at or below which it reads as open (in
    #                                between: keep)
    debounce_frames: Annotated[int, Interval(ge=1, le=300)] = 3  # a new state must be read
    #                                this many frames in a row to command it
    # weight of the newest P(closed) in a first-order low-pass before the hysteresis
    # (p_s = w p + (1 - w) p_s, restarted when the hand is lost); 1 = no filter
    smoothing: Annotated[float, Interval(gt=0.0, le=1.0)] = 1.0
    initial_closed: bool = False  # commanded state before the first reading (open)
    # the plain reading "closed" is P(closed) >= this; a command that differs from it is
    # flagged DEBOUNCED (the decision threshold a per-user calibration may move)
    decision_threshold: Probability = 0.5

    def __post_init__(self) -> None:
        if not (0.0 <= self.open_below <= self.close_above <= 1.0):
            raise UserError(f"gripper: open_below {self.open_below!r} and close_above "
                            f"{self.close_above!r}; expected 0 <= open_below <= close_above <= 1")
        if not (isinstance(self.decision_threshold, int | float)
                and self.open_below <= self.decision_threshold <= self.close_above):
            raise UserError(f"gripper: decision_threshold = {self.decision_threshold!r}; "
                            f"expected a number in [open_below, close_above] = "
                            f"[{self.open_below}, {self.close_above}]")
        if not (isinstance(self.smoothing, int | float) and 0.0 < self.smoothing <= 1.0):
            raise UserError(f"gripper: smoothing = {self.smoothing!r}; expected a weight in "
                            "(0, 1] (1 = no filter)")
        if not (isinstance(self.debounce_frames, int) and self.debounce_frames >= 1):
            raise UserError(f"gripper: debounce_frames = {self.debounce_frames!r}; expected an "
                            "integer >= 1 (1 = no debounce)")

    def to_dict(self) -> dict[str, float | int | bool]:
        return asdict(self)


class GripperDebouncer:
    """Open/closed command from a stream of P(closed): low-pass, hysteresis, then k-in-a-row
    debounce.

    The low-pass (``smoothing`` w < 1) averages P(closed) over the last frames with weights
    w, w(1 - w), ...: a misreading of one or two frames of a single-frame classifier no
    longer reaches the band's far side, at about (1 - w) / w frames of delay. The
    hysteresis band ``(open_below, close_above)`` keeps the previous reading, so a
    probability hovering near 0.5 does not flicker; the debounce then requires
    ``debounce_frames`` consecutive readings of the new state before the command changes,
    which delays every true change by ``debounce_frames - 1`` frames.
    """

    def __init__(self, cfg: GripperConfig = GripperConfig()) -> None:
        self.cfg = cfg
        self.closed = cfg.initial_closed  # commanded state
        self._reading = cfg.initial_closed  # hysteresis output
        self._run = 0  # consecutive readings that disagree with the command
        self._p: float | None = None  # low-passed P(closed); None = restart from the next

    def update(self, p_closed: float) -> bool:
        """Feed one P(closed); return the commanded state (True = closed)."""
        cfg = self.cfg
        w = cfg.smoothing
        p = p_closed if self._p is None else w * p_closed + (1.0 - w) * self._p
        self._p = p
        if p >= cfg.close_above:
            self._reading = True
        elif p <= cfg.open_below:
            self._reading = False
        if self._reading == self.closed:
            self._run = 0
        else:
            self._run += 1
            if self._run >= cfg.debounce_frames:
                self.closed = self._reading
                self._run = 0
        return self.closed

    def hold(self) -> bool:
        """No reading this frame (hand lost): keep the command and forget a pending change."""
        self._run = 0
        self._reading = self.closed
        self._p = None
        return self.closed
