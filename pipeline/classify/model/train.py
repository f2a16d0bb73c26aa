"""Training and held-out evaluation of one classifier on windows of hand crops.

Adam with a fixed number of epochs (:class:`TrainConfig`, from the profile); deterministic for
a seed on one CPU thread. Windows are rows into the frame array: ``rows`` (M, n) int64, the
last column the labelled frame. ``block`` > 1 trains on runs of consecutive windows whose
frames' features are computed once (docs/classifier.md, training and evaluation).
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, fields
from typing import Annotated, Any, Literal

import numpy as np
import torch
from annotated_types import Interval
from torch import nn

from pipeline.classify.model.networks import CNN, LRCN
from study.errors import UserError

LR_SCHEDULES = ("constant", "cosine")
# ranges of the settings (profile schema, pipeline.profiles)
Epochs = Annotated[int, Interval(ge=1, le=1000)]
Block = Annotated[int, Interval(ge=1, le=256)]
Schedule = Literal["constant", "cosine"]
Averaged = Annotated[int, Interval(ge=0, le=1000)]


@dataclass(frozen=True)
class TrainConfig:
    """How one grid cell trains (profile section ``classifier.train``)."""

    # ranges: checked when read from a profile (pipeline.profiles); the batch bounds the
    # memory of one step (batch_size x n crops and their activations)
    epochs: Epochs = 10  # passes over the training windows (fixed: no early stopping)
    batch_size: Annotated[int, Interval(ge=1, le=4096)] = 64  # windows per Adam step
    lr: Annotated[float, Interval(gt=0.0, le=1.0)] = 1e-3  # Adam learning rate (Keras'
    #                  default; the paper names no optimizer)
    windows_per_epoch: Annotated[int, Interval(ge=1, le=100_000_000)] | None = None
    #                  subsample this many training windows each epoch
    # (None = all); lets the quick profile see every part of the data in few steps
    block: Block = 1  # consecutive windows per block inside a batch; >1 computes each frame of a
    # block once and shares it (and its conv dropout mask) between overlapping windows: up to
    # n times cheaper for the LRCN. 1 = independent windows, as Keras' TimeDistributed training
    weight_decay: Annotated[float, Interval(ge=0.0, le=1.0)] = 0.0  # Adam L2 penalty
    #                  (Keras' default: none)
    amp: bool = False  # bfloat16 autocast of the forward pass on CUDA (ignored elsewhere);
    # off unless measured to keep accuracy on the device at hand (bench/gpu_cells.py)
    channels_last: bool = False  # NHWC layout of the conv weights and crops while training
    # (the same model, another summation order): faster for the quick profile's small convs
    # on CPU (bench/classifier.py, channels_last_speedup_*), so a profile choice
    lr_schedule: Schedule = "constant"  # "constant" (Keras' default) or "cosine": the rate falls
    # from lr to 0 over the run's steps, so the last weights are not one noisy step's
    average_epochs: Averaged = 0  # >0: the trained model is the mean of the weights after every
    # step of the last this-many epochs (stochastic weight averaging), not the last step's

    def __post_init__(self) -> None:
        if self.epochs < 1 or self.batch_size < 1 or self.block < 1 or not self.lr > 0:
            raise UserError(f"classifier.train: epochs, batch_size, block must be >= 1 and "
                            f"lr > 0; got {asdict(self)}")
        if self.windows_per_epoch is not None and self.windows_per_epoch < 1:
            raise UserError("classifier.train.windows_per_epoch must be >= 1 or null")
        if not 0 <= self.average_epochs <= self.epochs:
            raise UserError(f"classifier.train.average_epochs must be in 0..epochs "
                            f"({self.epochs}); got {self.average_epochs}")
        if self.lr_schedule not in LR_SCHEDULES:
            raise UserError(f"classifier.train.lr_schedule = {self.lr_schedule!r}; expected "
                            f"one of {list(LR_SCHEDULES)}")

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> TrainConfig:
        known = {f.name for f in fields(cls)}
        unknown = set(d) - known
        if unknown:
            raise UserError(f"classifier.train: unknown keys {sorted(unknown)}; expected "
                            f"some of {sorted(known)}")
        return cls(**d)


@dataclass
class WindowSet:
    """Windows over a shared frame array.

    frames : (N, 50, 50) uint8 {0, 1}, every crop of the dataset
    rows : (M, n) int64, frame rows of each window in time order (last = labelled frame)
    labels : (M,) int64, 0 open, 1 closed
    """

    frames: np.ndarray
    rows: np.ndarray
    labels: np.ndarray

    def __len__(self) -> int:
        return len(self.labels)


DEVICES = ("auto", "cpu", "cuda", "mps")


def resolve_device(name: str | torch.device | None = "auto") -> torch.device:
    """``"auto"`` → CUDA when torch sees it, else CPU; an unavailable device is a UserError."""
    if isinstance(name, torch.device):
        return name
    name = name or "auto"
    if name == "auto":
        return torch.device("cuda" if torch.cuda.is_available() else "cpu")
    if name not in DEVICES:
        raise UserError(f"--device {name!r}: expected one of {', '.join(DEVICES)}")
    if name == "cuda" and not torch.cuda.is_available():
        raise UserError("--device cuda: torch sees no CUDA device (this torch build or machine "
                        "has none); use --device cpu or auto")
    if name == "mps" and not (getattr(torch.backends, "mps", None)
                              and torch.backends.mps.is_available()):
        raise UserError("--device mps: torch sees no Apple MPS device; use --device cpu or auto")
    return torch.device(name)


def forward_rows(model: CNN | LRCN, frames: np.ndarray, rows: np.ndarray,
                 share: bool, channels_last: bool = False) -> torch.Tensor:
    """Logits (B, 2) of the windows ``rows`` (B, n); ``share`` computes each frame once.

    The crops go to the device of the model's parameters; ``channels_last`` lays them out
    NHWC for the convolutions.
    """
    if isinstance(model, CNN):
        rows = rows[:, -1:]
    b, n = rows.shape
    device = next(model.parameters()).device
    if share:
        uniq, inv = np.unique(rows, return_inverse=True)
        z = model.per_frame(_to_tensor(frames[uniq], device, channels_last))
        z = z[torch.from_numpy(inv.reshape(b, n)).to(device)]
    else:
        z = model.per_frame(_to_tensor(frames[rows.reshape(-1)], device,
                                       channels_last)).reshape(b, n, -1)
    return model.from_per_frame(z)


def _to_tensor(crops: np.ndarray, device: torch.device | None = None,
               channels_last: bool = False) -> torch.Tensor:
    """(M, 50, 50) uint8 → (M, 1, 50, 50) float32 on ``device``."""
    x = torch.from_numpy(crops)
    if device is not None and device.type != "cpu":
        x = x.to(device, non_blocking=True)
    x = x.to(torch.float32).unsqueeze(1)
    return x.contiguous(memory_format=torch.channels_last) if channels_last else x


def _autocast(device: torch.device, amp: bool):
    """bfloat16 autocast on CUDA when ``amp``; a no-op context elsewhere."""
    return torch.autocast("cuda", dtype=torch.bfloat16, enabled=amp and device.type == "cuda")


def _batches(n_windows: int, cfg: TrainConfig, rng: np.random.Generator) -> list[np.ndarray]:
    """Window positions of each batch of one epoch (blocks of ``cfg.block`` neighbours)."""
    m = cfg.block
    if m == 1:
        order = rng.permutation(n_windows)
    else:  # chunk the (time-sorted) windows into blocks from a random offset, shuffle blocks
        offset = int(rng.integers(m))
        starts = np.arange(-offset, n_windows, m)
        blocks = [np.arange(max(s, 0), min(s + m, n_windows)) for s in rng.permutation(starts)]
        order = np.concatenate(blocks)
    if cfg.windows_per_epoch is not None:
        order = order[:cfg.windows_per_epoch]
    return [order[i:i + cfg.batch_size] for i in range(0, len(order), cfg.batch_size)]


def steps_per_epoch(n_windows: int, cfg: TrainConfig, max_batches: int | None = None) -> int:
    """Adam steps of one epoch of :func:`fit` (the batches of :func:`_batches`)."""
    n = n_windows if cfg.windows_per_epoch is None else min(n_windows, cfg.windows_per_epoch)
    steps = -(-n // cfg.batch_size)
    return steps if max_batches is None else min(steps, max_batches)


def lr_schedule(opt: torch.optim.Optimizer, cfg: TrainConfig,
                per_epoch: int) -> torch.optim.lr_scheduler.LRScheduler | None:
    """The rate schedule of ``cfg.lr_schedule``, stepped after every Adam step (None: constant)."""
    if cfg.lr_schedule == "constant":
        return None
    total = max(cfg.epochs * per_epoch, 1)
    # cosine from lr at the first step to 0 after the last one
    return torch.optim.lr_scheduler.LambdaLR(
        opt, lambda step: 0.5 * (1.0 + np.cos(np.pi * min(step, total) / total)))


#: augmentation hook: (crops (M, 50, 50) uint8, group (M,) int, rng) -> augmented crops;
#: crops of one group (a window, or a block of overlapping windows) share one transform
Augment = Callable[[np.ndarray, np.ndarray, np.random.Generator], np.ndarray]
#: re-timing hook: (windows' frame rows (B, n) int, rng) -> rows (B, n), the last column kept
Retime = Callable[[np.ndarray, np.random.Generator], np.ndarray]


def _forward_augmented(model: CNN | LRCN, frames: np.ndarray, rows: np.ndarray, share: bool,
                       augment: Augment, rng: np.random.Generator,
                       channels_last: bool = False) -> torch.Tensor:
    """Like :func:`forward_rows`, on crops augmented once per window (or per shared block)."""
    if isinstance(model, CNN):
        rows = rows[:, -1:]
    b, n = rows.shape
    device = next(model.parameters()).device
    if share:  # windows of one block end at consecutive rows and share their frames
        group = np.concatenate([[0], np.cumsum(np.diff(rows[:, -1]) != 1)])
    else:
        group = np.arange(b)
    keys = group[:, None] * len(frames) + rows
    uniq, inv = np.unique(keys, return_inverse=True)
    crops = augment(np.asarray(frames[uniq % len(frames)]), uniq // len(frames), rng)
    z = model.per_frame(_to_tensor(np.ascontiguousarray(crops), device, channels_last))
    return model.from_per_frame(z[torch.from_numpy(inv.reshape(b, n)).to(device)])


def fit(model: CNN | LRCN, data: WindowSet, cfg: TrainConfig, seed: int,
        augment: Augment | None = None, *, retime: Retime | None = None,
        device: str | torch.device | None = None, channels_last: bool = False,
        max_batches: int | None = None) -> dict[str, Any]:
    """Train ``model`` in place on ``data``; returns the per-epoch training loss and timings.

    ``seed`` drives the batch order; the caller seeds torch (initial weights, dropout masks).
    ``augment`` (default none: the paper's method) transforms each batch's crops;
    ``retime`` (default none) re-times each batch's windows first
    (:func:`pipeline.classify.model.augment.temporal_rows`).
    device: where to train (None: where the model is; "auto" picks CUDA when present).
    max_batches: stop each epoch after this many batches (benchmarks time a fixed fraction).
    """
    aug_rng = np.random.default_rng([seed, 0xA06])
    if len(data) == 0:
        raise UserError("training fold has no labelled windows")
    dev = next(model.parameters()).device if device is None else resolve_device(device)
    model.to(dev)
    channels_last = channels_last or cfg.channels_last
    if channels_last:
        model.to(memory_format=torch.channels_last)
    rng = np.random.default_rng(seed)
    opt = torch.optim.Adam(model.parameters(), lr=cfg.lr, weight_decay=cfg.weight_decay)
    schedule = lr_schedule(opt, cfg, steps_per_epoch(len(data), cfg, max_batches))
    loss_fn = nn.CrossEntropyLoss()
    labels = torch.from_numpy(data.labels).to(dev)
    model.train()
    history, seen = [], 0
    # torch's AveragedModel keeps the running mean (no BatchNorm here, so nothing to refresh)
    averaged = torch.optim.swa_utils.AveragedModel(model) if cfg.average_epochs else None
    t0 = time.perf_counter()
    for epoch in range(cfg.epochs):
        total, count = 0.0, 0
        batches = _batches(len(data), cfg, rng)
        for idx in batches[:max_batches]:
            rows = data.rows[idx] if retime is None else retime(data.rows[idx], aug_rng)
            with _autocast(dev, cfg.amp):
                if augment is None:
                    logits = forward_rows(model, data.frames, rows,
                                          share=cfg.block > 1, channels_last=channels_last)
                else:
                    logits = _forward_augmented(model, data.frames, rows,
                                                cfg.block > 1, augment, aug_rng, channels_last)
            loss = loss_fn(logits.float(), labels[torch.from_numpy(idx).to(dev)])
            opt.zero_grad(set_to_none=True)
            loss.backward()
            opt.step()
            if schedule is not None:
                schedule.step()
            if averaged is not None and epoch >= cfg.epochs - cfg.average_epochs:
                averaged.update_parameters(model)
            total += loss.item() * len(idx)
            count += len(idx)
        history.append(total / count)
        seen += count
    seconds = time.perf_counter() - t0
    if averaged is not None:
        with torch.no_grad():
            for p, q in zip(model.parameters(), averaged.module.parameters(), strict=True):
                p.copy_(q)
    if channels_last:  # back to the default layout: saved and streamed models expect it
        model.to(memory_format=torch.contiguous_format)
    model.eval()
    return {"train_loss": history, "train_windows": seen, "train_seconds": seconds}


@torch.inference_mode()
def predict_proba(model: CNN | LRCN, data: WindowSet, chunk: int = 128, *,
                  amp: bool = False) -> np.ndarray:
    """P(closed) (M,) float64 for every window, in eval mode, frames computed once per chunk.

    Runs where the model's parameters are (``amp``: bfloat16 autocast there if CUDA).
    chunk: windows per forward pass; 128 was faster than 512 and 2,048 on 2 CPU cores
    (``bench/classifier.py``, ``eval_windows_per_s_chunk*``).
    """
    model.eval()
    dev = next(model.parameters()).device
    out = []
    for i in range(0, len(data), chunk):
        with _autocast(dev, amp):
            logits = forward_rows(model, data.frames, data.rows[i:i + chunk], share=True)
        out.append(torch.softmax(logits.float().cpu().double(), dim=1)[:, 1].numpy())
    return np.concatenate(out) if out else np.zeros(0)


def metrics(p_closed: np.ndarray, labels: np.ndarray) -> dict[str, float]:
    """Accuracy (%) at p = 0.5 and mean cross-entropy (nats) of P(closed) against 0/1 labels."""
    if len(labels) == 0:
        raise UserError("test fold has no labelled windows")
    p = np.clip(p_closed, 1e-12, 1 - 1e-12)
    y = labels.astype(bool)
    acc = 100.0 * float(np.mean((p_closed > 0.5) == y))
    loss = float(-np.mean(np.where(y, np.log(p), np.log1p(-p))))
    return {"accuracy": acc, "loss": loss, "n_test": int(len(labels))}
