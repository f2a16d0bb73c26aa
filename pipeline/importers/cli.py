"""Import real recordings (ROS bags, Azure Kinect .mkv, body-tracker files) as an episode."""

from __future__ import annotations

import argparse
from pathlib import Path

from pipeline.importers.assemble import KINDS, ImportOptions, import_recording
from pipeline.importers.bodies import FORMATS
from pipeline.rosmsg import COMPRESSIONS


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("sources", nargs="*", type=Path, metavar="SOURCE",
                   help="one recording: ROS 1 .bag file(s) and/or a ROS 2 bag (.mcap, .db3 or "
                        "its folder), merged by topic, or an Azure Kinect .mkv; none for a "
                        "body-only --kind calibration --body FILE")
    p.add_argument("--out", required=True, type=Path, help="episode folder")
    p.add_argument("--participant", required=True, help="participant id, e.g. p3")
    p.add_argument("--episode", required=True, help="episode id, e.g. e1")
    p.add_argument("--kind", choices=KINDS, default="hands",
                   help="hands: depth + skeleton; calibration: skeleton + keypose prompts")
    p.add_argument("--depth-topic", help="depth image topic (default: the one depth stream)")
    p.add_argument("--info-topic", help="camera info topic (default: the one beside the depth)")
    p.add_argument("--body-topic",
                   help="MarkerArray or PoseArray body topic (default: the one there is)")
    p.add_argument("--body", type=Path, dest="body_file",
                   help="body file: Kinect v2 JSON, NTU .skeleton or k4abt JSON")
    p.add_argument("--body-format", choices=FORMATS, help="format of --body (default: by content)")
    p.add_argument("--force-body", action="store_true",
                   help="import a body whose hand joint disagrees with the depth at its pixel")
    p.add_argument("--body-id", help="which tracked body (default: the one tracked longest)")
    p.add_argument("--body-time-offset", metavar="SECONDS|start",
                   help="seconds added to the body stamps, or 'start' to align the first body "
                        "frame with the first depth frame")
    labels = p.add_mutually_exclusive_group()
    labels.add_argument("--labels-topic", help="std_msgs label topic (0 open / 1 closed, or "
                                               "the keypose index for --kind calibration)")
    labels.add_argument("--labels-csv", type=Path,
                        help="CSV start_s,end_s,label (seconds from the first frame)")
    p.add_argument("--fps", type=float, help="nominal frame rate (default: from the stamps)")
    p.add_argument("--depth-unit", type=float, dest="depth_unit_m",
                   help="metres per unit of mono16 depth (default: the bag's Depth Units, "
                        "else 0.001)")
    p.add_argument("--calibration", type=Path,
                   help="Azure Kinect calibration.json of an .mkv (default: the one in the "
                        ".mkv); refused for a bag")
    p.add_argument("--intrinsics", nargs="+", metavar="FX|FILE",
                   help="depth intrinsics of a bag without a CameraInfo: fx fy cx cy [width "
                        "height] in pixels, or a camera_calibration YAML file")
    p.add_argument("--compression", choices=COMPRESSIONS, default="none",
                   help="chunk compression of the episode (default: none, as the drivers "
                        "record; zstd makes depth about 2x smaller at about 4 ms a frame)")
    p.add_argument("--force", action="store_true", help="replace an existing episode file")


def _number(text: str) -> bool:
    try:
        float(text)
    except ValueError:
        return False
    return True


def _split_intrinsics(args: argparse.Namespace) -> None:
    """``--intrinsics`` takes one or more values, so a SOURCE after it lands there: the
    values after the numbers (or after the one calibration file) are SOURCE files."""
    values = args.intrinsics
    if not values or len(values) < 2:
        return
    n = 1 if not _number(values[0]) else next(
        (i for i, v in enumerate(values) if not _number(v)), len(values))
    args.sources = [*args.sources, *(Path(v) for v in values[n:])]
    args.intrinsics = values[:n]


def run(args: argparse.Namespace) -> int:
    _split_intrinsics(args)
    opts = ImportOptions(**{k: getattr(args, k) for k in ImportOptions.__dataclass_fields__})
    s = import_recording(list(args.sources), args.out, opts)
    if s["depth"]:
        depth = f"{s['width']}x{s['height']} depth (intrinsics: {s['intrinsics']})"
    else:
        depth = "no depth (body-only calibration)" if s["body_only"] else \
            "no depth (a calibration episode keeps the skeleton and prompts)"
    print(f"import: {s['frames']} frames ({s['with_body']} with a body, {s['labelled']} "
          f"labelled), {depth}, in {s['seconds']} s -> {s['target']}")
    return 0
