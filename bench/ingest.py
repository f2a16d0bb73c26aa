"""Ingest throughput and its cost over decoding alone, on the default episodes.

Both passes run side by side in one process on the same files: "decode" reads and decodes
every message (the floor any consumer of the bag pays); "ingest" does the same plus the hand
crop of every frame. Prints and writes ``bench/results/ingest.json``:
``ingest_fps`` (frames per second, one process) and ``ingest_over_decode`` (time ratio).
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

from pipeline.episode import open_episode
from pipeline.hands import CropConfig, crop_hand


def decode_only(paths: list[Path]) -> int:
    n = 0
    for p in paths:
        for _ in open_episode(p).frames():
            n += 1
    return n


def decode_and_crop(paths: list[Path]) -> int:
    n, cfg = 0, CropConfig()
    for p in paths:
        reader = open_episode(p)
        for frame in reader.frames():
            crop_hand(frame.depth_mm, frame.joints, reader.intrinsics, cfg)
            n += 1
    return n


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--episodes", type=Path, default=Path("dataset/derived/episodes"))
    ap.add_argument("--out", type=Path, default=Path("bench/results/ingest.json"))
    ap.add_argument("--limit", type=int, default=0, help="episodes to use (0 = all)")
    ap.add_argument("--repeats", type=int, default=2)
    args = ap.parse_args()
    paths = sorted(args.episodes.glob("*.mcap"))[: args.limit or None]
    decode_only(paths[:1])  # warm the page cache and imports
    t_dec, t_ing, n = [], [], 0
    for _ in range(args.repeats):  # interleaved so both see the same machine state
        t = time.perf_counter()
        n = decode_only(paths)
        t_dec.append(time.perf_counter() - t)
        t = time.perf_counter()
        decode_and_crop(paths)
        t_ing.append(time.perf_counter() - t)
    dec, ing = min(t_dec), min(t_ing)
    result = {"episodes": len(paths), "frames": n, "decode_s": round(dec, 3),
              "ingest_s": round(ing, 3), "ingest_fps": round(n / ing, 1),
              "decode_fps": round(n / dec, 1), "ingest_over_decode": round(ing / dec, 3)}
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(result, indent=2) + "\n")
    print(f"ingest: {result['ingest_fps']} frames/s; decode only: {result['decode_fps']} "
          f"frames/s; ingest/decode = {result['ingest_over_decode']} (goal <= 1.3)")


if __name__ == "__main__":
    main()
