"""Import speed: ``python -m pipeline import`` against decoding the same depth frames alone.

Recordings in real drivers' layouts are written first, from the same synthetic frames:
kinect2_bridge's ROS 1 bag (raw 16UC1 512 x 424, the Kinect SDK body as JSON), the Azure
Kinect ROS driver's ROS 2 MCAP bag (raw 16UC1 640 x 576, MarkerArray bodies) and a
RealSense ROS 2 bag of the compressedDepth transport (PNG, 640 x 480, k4abt body JSON).
Then, side by side in one process, "decode" reads every depth message of the bag with
rosbags and turns it into a depth array (the floor any reader of the bag pays: for raw
images a zero-copy view, for compressedDepth the PNG decoding) and "import" runs the whole
import (decode, body matching, writing the episode). Prints and writes
``bench/results/import.json``: per layout and overall (summed times) ``import_over_decode``
(goal <= 1.3) and the import's frames per second. "write" times the episode writer alone on
the imported episode held in memory (uncompressed chunks, the import's default), so
``import_over_decode_plus_write`` shows what the import adds beyond reading the bag and
writing the episode; "body" times decoding the body stream alone (the JSON file, or the
bag's MarkerArray topic through rosbags), for ``import_over_decode_with_body``. The body
plausibility check (pipeline/importers/plausible.py) is measured side by side: the import
against the same import with the check replaced by a no-op (``import_without_check_s``),
interleaved, and the check's own time inside the import (``body_check_s``);
``body_check_over_import`` (goal <= 0.05) is their share of the import.
"""

from __future__ import annotations

import argparse
import json
import shutil
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

# this checkout's pipeline, and the driver-layout writers the round-trip tests use
_ROOT = Path(__file__).resolve().parents[1]
sys.path[:0] = [str(_ROOT), str(_ROOT / "tests")]

from _fixtures_import import (  # noqa: E402
    AZURE_NFOV,
    D435,
    k4abt_json,
    kinect2_json,
    write_azure_ros,
    write_json,
    write_kinect2_bridge,
    write_realsense,
)

from pipeline.episode import read_episode, write_episode  # noqa: E402
from pipeline.importers import assemble  # noqa: E402
from pipeline.importers.assemble import (  # noqa: E402
    ImportOptions,
    body_from_bag,
    import_recording,
)
from pipeline.importers.bags import COMPRESSED, Bag  # noqa: E402
from pipeline.importers.bodies import read_body_file  # noqa: E402
from pipeline.importers.depth import compressed_to_mm, image_to_mm  # noqa: E402
from pipeline.kinect import KINECT_V2  # noqa: E402
from pipeline.synth.episodes import SynthConfig, generate_episode  # noqa: E402
from pipeline.synth.people import sample_people  # noqa: E402


def decode_only(bag_path: Path, topic: str) -> int:
    """rosbags read + deserialise + depth array of every frame on ``topic``."""
    n = 0
    with Bag([bag_path]) as bag:
        decode = compressed_to_mm if bag.topics[topic] == COMPRESSED else image_to_mm
        for _, msg in bag.messages(topic):
            decode(msg, topic)
            n += 1
    return n


def body_only(bag_path: Path, body_file: Path | None) -> None:
    """Decoding the body stream alone: the body file, else the bag's body topic (rosbags)."""
    if body_file is not None:
        read_body_file(body_file, None, None)
        return
    with Bag([bag_path]) as bag:
        body_from_bag(bag, ImportOptions("b1", "e1"))


def import_without_check(bag: Path, out: Path, opts: ImportOptions) -> float:
    """The import's time with the body plausibility check replaced by a no-op."""
    real = assemble.check_body_depth
    assemble.check_body_depth = lambda joints, *a, **k: None  # type: ignore[assignment]
    try:
        t = time.perf_counter()
        import_recording([bag], out, opts)
        return time.perf_counter() - t
    finally:
        assemble.check_body_depth = real


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=Path("bench/results/import.json"))
    ap.add_argument("--frames", type=int, default=90)
    ap.add_argument("--repeats", type=int, default=3)
    args = ap.parse_args()
    work = Path(tempfile.mkdtemp(prefix="bench-import-"))
    try:
        person = sample_people(1, seed=5)[0]
        layouts = {}
        ep = generate_episode(person, 0, SynthConfig(), intr=KINECT_V2, n_frames=args.frames)[0]
        body = write_json(work / "body.json", kinect2_json(ep, np.full(len(ep), 2)))
        layouts["kinect2_bridge"] = (write_kinect2_bridge(work / "k2.bag", ep),
                                     "/kinect2/sd/image_depth", body)
        ep = generate_episode(person, 1, SynthConfig(), intr=AZURE_NFOV,
                              n_frames=args.frames)[0]
        layouts["azure_kinect_ros"] = (write_azure_ros(work / "azure", ep),
                                       "/depth/image_raw", None)
        ep = generate_episode(person, 2, SynthConfig(), intr=D435, n_frames=args.frames)[0]
        layouts["realsense_compressed_depth"] = (
            write_realsense(work / "rs", ep, compressed=True),
            "/camera/depth/image_rect_raw/compressedDepth",
            write_json(work / "k4abt.json", k4abt_json(ep)))
        result: dict = {"frames_per_layout": args.frames, "repeats": args.repeats,
                        "layouts": {}}
        tot_dec = tot_imp = tot_body = tot_nochk = tot_chk = 0.0
        for name, (bag, topic, body_file) in layouts.items():
            decode_only(bag, topic)  # warm the page cache and imports
            t_dec, t_imp, t_wr, t_body, t_nochk, t_chk = [], [], [], [], [], []
            for r in range(args.repeats):  # interleaved so all see the same machine state
                t = time.perf_counter()
                n = decode_only(bag, topic)
                t_dec.append(time.perf_counter() - t)
                t = time.perf_counter()
                body_only(bag, body_file)
                t_body.append(time.perf_counter() - t)
                opts = ImportOptions("b1", f"{name.replace('_', '')}{r}", body_file=body_file)
                if r % 2:  # with and without the body check, each first in turn
                    t_nochk.append(import_without_check(bag, work / "nocheck", opts))
                t = time.perf_counter()
                done = import_recording([bag], work / "out", opts)
                t_imp.append(time.perf_counter() - t)
                t_chk.append(done["body_check_s"])
                if not r % 2:
                    t_nochk.append(import_without_check(bag, work / "nocheck", opts))
                episode = read_episode(done["target"])
                t = time.perf_counter()
                write_episode(work / "write" / f"w{r}.mcap", episode, compression="none")
                t_wr.append(time.perf_counter() - t)
            dec, imp, wr, body = min(t_dec), min(t_imp), min(t_wr), min(t_body)
            nochk, chk = min(t_nochk), float(np.median(t_chk))
            tot_dec, tot_imp, tot_body = tot_dec + dec, tot_imp + imp, tot_body + body
            tot_nochk, tot_chk = tot_nochk + nochk, tot_chk + chk
            result["layouts"][name] = {"frames": n, "decode_s": round(dec, 3),
                                       "body_decode_s": round(body, 3),
                                       "import_s": round(imp, 3), "write_s": round(wr, 3),
                                       "import_over_decode_with_body": round(imp / (dec + body),
                                                                             3),
                                       "import_over_decode_plus_write": round(imp / (dec + wr),
                                                                              3),
                                       "import_without_check_s": round(nochk, 3),
                                       "body_check_s": round(chk, 4),
                                       "body_check_over_import": round(chk / imp, 4),
                                       "import_fps": round(n / imp, 1),
                                       "import_over_decode": round(imp / dec, 3)}
        result["import_over_decode"] = round(tot_imp / tot_dec, 3)
        result["import_over_decode_with_body"] = round(tot_imp / (tot_dec + tot_body), 3)
        # the plausibility check's share of the import: its own time, and side by side
        result["body_check_over_import"] = round(tot_chk / tot_imp, 4)
        result["import_over_import_without_check"] = round(tot_imp / tot_nochk, 3)
    finally:
        shutil.rmtree(work, ignore_errors=True)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(result, indent=2) + "\n")
    for name, r in result["layouts"].items():
        print(f"import {name}: {r['import_fps']} frames/s; import/decode = "
              f"{r['import_over_decode']}")
    print(f"import/decode overall = {result['import_over_decode']} (goal <= 1.3); "
          f"import/(decode of depth and body) = {result['import_over_decode_with_body']}")
    print(f"body plausibility check: {100 * result['body_check_over_import']:.2f} % of the "
          f"import (goal <= 5 %); import with/without it = "
          f"{result['import_over_import_without_check']}")


if __name__ == "__main__":
    main()
