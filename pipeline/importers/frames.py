"""Depth frames decoded on demand, a few frames ahead of the episode writer.

The importer keeps the bag's messages (raw or PNG bytes, as recorded) and decodes each
depth image only when the writer asks for it, in worker threads that run ahead: PNG
decoding (OpenCV) releases the GIL, as do the writer's file writes and chunk compression,
so decoding and writing overlap instead of adding up, and a long recording is never held
decoded in memory.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from concurrent.futures import Future, ThreadPoolExecutor
from typing import Any

import numpy as np

from pipeline.importers import ImportFailure


class LazyDepth:
    """A read-once sequence of (H, W) uint16 mm frames: ``frames[t]`` in increasing t.

    items: the recorded messages in frame order; decode(item) -> (H, W) uint16 mm.
    The first frame is decoded up front to learn the size (``shape``: (T, H, W)); a frame
    of another size raises :class:`ImportFailure` when it is reached. ``workers`` threads
    decode ahead (more than one pays only for decoders that release the GIL: PNG).
    """

    dtype = np.dtype(np.uint16)  # what decode returns; the writer's checks read it

    def __init__(self, items: Sequence[Any], decode: Callable[[Any], np.ndarray], where: str,
                 ahead: int = 6, workers: int = 1):
        if not items:
            raise ImportFailure(f"{where}: holds no depth frames")
        self.items, self.decode, self.where, self.ahead = list(items), decode, where, ahead
        self.workers = max(1, workers)
        first = decode(self.items[0])
        self.shape = (len(self.items), *first.shape)
        self._done: dict[int, np.ndarray] = {0: first}
        self._pool: ThreadPoolExecutor | None = None
        self._futures: dict[int, Future[np.ndarray]] = {}

    def __len__(self) -> int:
        return len(self.items)

    def _ensure_pool(self) -> ThreadPoolExecutor:
        if self._pool is None:
            self._pool = ThreadPoolExecutor(max_workers=self.workers,
                                            thread_name_prefix="depth")
        return self._pool

    def sample(self, indices: Sequence[int]) -> list[np.ndarray]:
        """Frames ``indices`` decoded now (in the worker threads) and kept for the writer,
        so that a check before writing decodes nothing twice."""
        pool = self._ensure_pool()
        for k in indices:
            if k not in self._done and k not in self._futures:
                self._futures[k] = pool.submit(self.decode, self.items[k])
        for k in indices:
            if k not in self._done:
                self._done[k] = self._futures.pop(k).result()
        return [self._done[k] for k in indices]

    def __getitem__(self, t: int) -> np.ndarray:
        if t in self._done:
            frame = self._done.pop(t)
        else:
            pool = self._ensure_pool()
            for k in range(t, min(t + self.ahead + 1, len(self.items))):
                if k not in self._futures and k not in self._done:
                    self._futures[k] = pool.submit(self.decode, self.items[k])
            frame = self._futures.pop(t).result()
        if frame.shape != self.shape[1:]:
            raise ImportFailure(f"{self.where}: depth frame {t} is {frame.shape[1]}x"
                                f"{frame.shape[0]}, the first is {self.shape[2]}x"
                                f"{self.shape[1]}")
        self.items[t] = None  # decoded once: let the recorded bytes go
        return frame

    def close(self) -> None:
        if self._pool is not None:
            for f in self._futures.values():
                f.cancel()
            self._pool.shutdown(wait=True)
            self._pool = None
