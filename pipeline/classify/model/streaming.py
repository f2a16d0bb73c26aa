"""Streaming inference: one hand crop in, P(closed) of the window ending at it out.

:class:`StreamingClassifier` computes each frame's conv features and LSTM input projection
once and keeps the n windows that contain the newest frame in flight (a ring buffer of n
LSTM states); :func:`predict_episode` gives the same answers offline for crops (T, 50, 50)
-> (T,). Both equal the window model on the clamped windows ``max(t - n + 1, 0) .. t``.

Method: docs/classifier.md, *Using a trained model* ("Streaming").
"""

from __future__ import annotations

import numpy as np
import torch

from pipeline.classify.model.networks import CNN, LRCN
from pipeline.classify.model.train import WindowSet, predict_proba
from pipeline.synth.handbank import BankCrops


class StreamingClassifier:
    """Frame-at-a-time classifier around a trained CNN or LRCN.

    Parameters
    ----------
    model : CNN | LRCN
        A trained model (e.g. from :func:`pipeline.classify.load_model`); put in eval mode.

    Examples
    --------
    >>> clf = StreamingClassifier(model)          # doctest: +SKIP
    >>> p_closed = clf.push(crop)  # crop (50, 50) {0, 1}  # doctest: +SKIP
    """

    def __init__(self, model: CNN | LRCN) -> None:
        self.model = model.eval()
        self.n = model.config.n
        self._device = next(model.parameters()).device  # crops go where the model is
        self._h: torch.Tensor | None = None  # (n, U) in-flight LSTM states; slot = window end % n
        self._c: torch.Tensor | None = None
        self._count = 0  # frames pushed since reset

    def reset(self) -> None:
        """Forget the buffered frames (call at the start of an episode or after a tracking loss)."""
        self._h = self._c = None
        self._count = 0

    @property
    def ready(self) -> bool:
        """Whether n real frames have been pushed since the last reset (no padding in use)."""
        return self._count >= self.n

    @torch.inference_mode()
    def push(self, crop: np.ndarray | torch.Tensor) -> float:
        """Add one crop (50, 50) {0, 1}; return P(closed) of the window ending at it."""
        x = torch.as_tensor(np.asarray(crop), dtype=torch.float32)
        if self._device.type != "cpu":
            x = x.to(self._device)
        if x.shape != (50, 50):
            raise ValueError(f"StreamingClassifier.push: crop of shape {tuple(x.shape)}; "
                             "expected (50, 50)")
        z = self.model.per_frame(x.reshape(1, 1, 50, 50))
        if isinstance(self.model, CNN):
            logits = self.model.from_per_frame(z.unsqueeze(1))
        else:
            logits = self._push_lrcn(z)
        self._count += 1
        return float(torch.softmax(logits[0].cpu().double(), dim=0)[1])

    def _push_lrcn(self, xp: torch.Tensor) -> torch.Tensor:
        """Advance the in-flight windows with the projection xp (1, 4U); logits (1, 2)."""
        lstm, n, t = self.model.lstm, self.n, self._count
        if self._h is None:  # padded start: the window ending at j has seen frame 0 (n - j) times
            h = xp.new_zeros(1, lstm.units)
            c = xp.new_zeros(1, lstm.units)
            hs, cs = [], []
            for _ in range(n):
                h, c = lstm.step(xp, h, c)
                hs.append(h)
                cs.append(c)
            self._h = torch.cat(hs[::-1])  # slot j (window ending at j) after n - j steps
            self._c = torch.cat(cs[::-1])
        else:
            self._h, self._c = lstm.step(xp.expand(n, -1), self._h, self._c)
        slot = t % n
        logits = self.model.from_state(self._h[slot:slot + 1])
        self._h[slot] = 0.0  # this slot now holds the window ending at t + n, not started yet
        self._c[slot] = 0.0
        return logits


def episode_rows(t: int, n: int) -> np.ndarray:
    """Rows (t, n) of the clamped windows ``max(i - n + 1, 0) .. i`` of a t-frame episode."""
    return np.maximum(np.arange(t)[:, None] - np.arange(n)[::-1], 0)


def predict_episode(model: CNN | LRCN, crops: np.ndarray) -> np.ndarray:
    """P(closed) (T,) for every frame of one episode's crops (T, 50, 50), as streaming gives it."""
    crops = np.ascontiguousarray(crops, dtype=np.uint8)
    rows = episode_rows(len(crops), model.config.n)
    return predict_proba(model, WindowSet(crops, rows, np.zeros(len(crops), np.int64)))


def classify_bank(bank: BankCrops, model: object) -> np.ndarray:
    """P(closed) (T,) of ``model`` on a rendered bank, NaN where the crop was lost.

    Streams as the teleop loop does: the window restarts after every lost crop (each run of
    valid crops is one ``predict_episode``, which equals ``StreamingClassifier.push`` after
    a reset).
    """
    p = np.full(len(bank.valid), np.nan)
    edges = np.flatnonzero(np.diff(np.concatenate([[0], bank.valid.astype(np.int8), [0]])))
    for a, b in zip(edges[::2], edges[1::2], strict=True):
        p[a:b] = predict_episode(model, bank.crops[a:b])  # type: ignore[arg-type]
    return p
