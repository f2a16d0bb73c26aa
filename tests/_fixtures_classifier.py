"""Small synthetic hand datasets and profiles for the classifier tests (written to tmp dirs)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pandas as pd

from pipeline.hands import CropConfig
from pipeline.hands_dataset import write_hands


def blob(rng: np.random.Generator, closed: bool, noise: float) -> np.ndarray:
    """A (50, 50) {0,1} crop: a disc (closed fist) or a disc with finger bars (open hand)."""
    yy, xx = np.mgrid[:50, :50]
    cy, cx = 25 + rng.normal(0, 2, 2)
    img = (yy - cy) ** 2 + (xx - cx) ** 2 < (10 + rng.normal(0, 1)) ** 2
    if not closed:
        for k in range(4):
            x0 = int(cx - 9 + 6 * k)
            img[max(int(cy) - 22, 0):int(cy), x0:x0 + 3] = True
    flip = rng.random((50, 50)) < noise
    return (img ^ flip).astype(np.uint8)


def make_hands(directory: Path, people: int = 4, episodes: int = 2, frames: int = 60,
               noise: float = 0.05, seed: int = 0, invalid_every: int = 0) -> Path:
    """Write a hand dataset like an ingest (pipeline.hands_dataset.write_hands): labels in
    runs of 8-20 frames."""
    rng = np.random.default_rng(seed)
    crops, rows = [], []
    for p in range(people):
        for e in range(episodes):
            label, left = int(rng.integers(2)), 0
            for t in range(frames):
                if left == 0:
                    label, left = 1 - label, int(rng.integers(8, 21))
                left -= 1
                valid = not (invalid_every and t % invalid_every == invalid_every - 1)
                img = blob(rng, bool(label), noise) if valid else np.zeros((50, 50), np.uint8)
                crops.append(img)
                nan = float("nan")
                rows.append({"participant": f"syn{p + 1:02d}", "episode": f"e{e + 1}",
                             "frame": t, "time": t / 30.0, "stamp_ns": int(t * 1e9 / 30),
                             "label": label, "valid": valid, "reason": "" if valid else "x",
                             "u": 256.0 if valid else nan, "v": 212.0 if valid else nan,
                             "hand_depth_m": 1.8 if valid else nan,
                             "side_px": 33.3 if valid else nan,
                             "hand_fraction": float(img.mean())})
    index = pd.DataFrame(rows)
    index.insert(0, "row", np.arange(len(index), dtype=np.int64))
    index["label"] = index["label"].astype(np.int8)
    sources = [{"participant": f"syn{p + 1:02d}", "episode": f"e{e + 1}", "file": "(fixture)",
                "sha256": "", "frames": frames, "valid": None}
               for p in range(people) for e in range(episodes)]
    write_hands(directory, np.stack(crops), index, CropConfig().to_dict(), sources)
    return directory


def tiny_profile(path: Path, **overrides) -> Path:
    """A profile file with a 2-config CNN grid, a 2-config LRCN grid and a 2-length study."""
    sec = {
        "seed": 0, "protocols": ["episode", "person"], "test_n": 4,
        "train": {"epochs": 2, "batch_size": 16, "lr": 0.003, "windows_per_epoch": 96},
        "cnn": {"kernels": [[5]], "filters": [2], "dense": [[8, 0]],
                "dropout": [[0.0, 0.0], [0.5, 0.5]]},
        "lrcn": {"kernels": [[5]], "filters": [2], "units": [4, 6], "dropout": [[0.0, 0.0]],
                 "n": 4, "train": {"block": 4}},
        "seqlen": [2, 4], "top": 10,
    }
    sec.update(overrides)
    path.write_text(json.dumps({"classifier": sec}))
    return path
