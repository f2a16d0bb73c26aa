"""Model files: weights in safetensors (no code is executed on load) beside a JSON config.

``<stem>.safetensors`` holds the state dict; ``<stem>.json`` holds
``{"format": FORMAT, "version": VERSION, "config": cfg.to_dict(), "weights": count, ...}``
plus free metadata (metrics, dataset hash, training settings). Loading checks the format tag,
rebuilds the model from the config and requires the exact set of tensor names and shapes.

Both files may come from elsewhere, so the JSON side is read within :mod:`study.jsonio`'s
bounds, its configuration is checked against the model bounds of
:mod:`pipeline.classify.model.networks` before any module is built, the tensors' names, shapes and
dtypes are compared with the configuration's from the safetensors header before any tensor
is read, and a NaN or infinite weight is refused.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any, Final

import torch
from safetensors import SafetensorError, safe_open
from safetensors.torch import load_file, save_file

from pipeline.classify.model.networks import (
    CNN,
    LRCN,
    ModelConfig,
    build_model,
    config_from_dict,
    weight_count,
)
from pipeline.classify.model.train import resolve_device
from study.atomic import atomic_path, write_json
from study.errors import UserError
from study.jsonio import read_json

FORMAT: Final = "tps-lrcn-teleop/hand-state-classifier"
VERSION: Final = 1


def _paths(path: str | os.PathLike[str]) -> tuple[Path, Path]:
    p = Path(path)
    stem = p.with_suffix("") if p.suffix in (".safetensors", ".json") else p
    return stem.with_suffix(".safetensors"), stem.with_suffix(".json")


def save_model(model: CNN | LRCN, path: str | os.PathLike[str],
               meta: dict[str, Any] | None = None) -> tuple[Path, Path]:
    """Write ``<stem>.safetensors`` and ``<stem>.json`` atomically; returns both paths."""
    st, js = _paths(path)
    tensors = {k: v.detach().contiguous().cpu() for k, v in model.state_dict().items()}
    with atomic_path(st, suffix=".safetensors") as tmp:
        save_file(tensors, str(tmp), metadata={"format": FORMAT, "version": str(VERSION)})
    write_json(js, {"format": FORMAT, "version": VERSION, "config": model.config.to_dict(),
                    "weights": weight_count(model.config), **(meta or {})})
    return st, js


def read_meta(path: str | os.PathLike[str]) -> dict[str, Any]:
    """The JSON side of a model file, checked for format and version and its configuration
    for the model bounds (:func:`meta_config`)."""
    _, js = _paths(path)
    if not js.is_file():
        raise UserError(f"model config {js} not found (expected beside the .safetensors file)")
    try:
        meta = read_json(js)
    except UserError as exc:
        raise UserError(f"model config {exc}") from None
    if not isinstance(meta, dict) or meta.get("format") != FORMAT:
        raise UserError(f"model config {js}: not a hand-state classifier file "
                        f"(expected format {FORMAT!r})")
    if meta.get("version") != VERSION:
        raise UserError(f"model config {js}: version {meta.get('version')!r}; this code reads "
                        f"version {VERSION}")
    meta_config(meta, js)
    return meta


def meta_config(meta: dict[str, Any], where: str | os.PathLike[str]) -> ModelConfig:
    """The configuration of a model file's JSON side, checked against the model bounds
    (kernel sides, filters, dense sizes, LSTM units, window n, dropout, weight count) before
    anything is built from it."""
    try:
        return config_from_dict(meta.get("config"))
    except UserError as exc:
        raise UserError(f"model config {where}: {exc}") from None


def _check_header(st: Path, js: Path, cfg: ModelConfig, expected: dict[str, tuple]) -> None:
    """The tensors the safetensors header declares must be the configuration's, in float32,
    before any is read (a foreign file may declare anything)."""
    try:
        with safe_open(str(st), framework="pt") as f:
            got = {k: tuple(f.get_slice(k).get_shape()) for k in f.keys()}
            dtypes = {f.get_slice(k).get_dtype() for k in f.keys()}
    except (SafetensorError, OSError, ValueError) as exc:
        raise UserError(f"model weights {st}: not a readable safetensors file ({exc})") from None
    if got != expected:
        diff = sorted(set(expected.items()) ^ set(got.items()))[:3]
        raise UserError(f"model weights {st} do not fit the configuration in {js.name} "
                        f"({cfg.cid}); first differences: {diff}")
    if dtypes - {"F32"}:
        raise UserError(f"model weights {st}: expected float32 tensors, got "
                        f"{', '.join(sorted(dtypes))}")


def load_model(path: str | os.PathLike[str], device: str | None = None) -> CNN | LRCN:
    """Load a model saved by :func:`save_model` (either file's path, or the stem), in eval mode.

    device: "auto" | "cpu" | "cuda" | "mps" (None: CPU); an absent device is a UserError.

    Raises :class:`UserError` for a missing, corrupt or foreign file, or weights that do not
    fit the configuration.
    """
    st, js = _paths(path)
    meta = read_meta(js)
    cfg = meta_config(meta, js)  # within the model bounds: nothing huge is built below
    if not st.is_file():
        raise UserError(f"model weights {st} not found")
    model = build_model(cfg)
    expected = {k: tuple(v.shape) for k, v in model.state_dict().items()}
    _check_header(st, js, cfg, expected)
    try:
        tensors = load_file(str(st))
    except (SafetensorError, OSError, ValueError) as exc:
        raise UserError(f"model weights {st}: not a readable safetensors file ({exc})") from None
    got = {k: tuple(v.shape) for k, v in tensors.items()}
    if got != expected:
        diff = sorted(set(expected.items()) ^ set(got.items()))[:3]
        raise UserError(f"model weights {st} do not fit the configuration in {js.name} "
                        f"({cfg.cid}); first differences: {diff}")
    if any(t.dtype != torch.float32 for t in tensors.values()):
        raise UserError(f"model weights {st}: expected float32 tensors")
    for name, t in tensors.items():
        if not bool(torch.isfinite(t).all()):
            raise UserError(f"model weights {st}: tensor {name!r} holds NaN or infinite "
                            "values; expected finite weights")
    model.load_state_dict(tensors)
    if device is not None:
        model.to(resolve_device(device))
    return model.eval()
