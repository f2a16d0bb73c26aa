"""``python -m pipeline <stage>``: the data and model stages of the project."""

from __future__ import annotations

import sys

from pipeline.cli import run_commands

# stage name -> module defining add_arguments(parser) and run(args)
COMMANDS: dict[str, str] = {
    "synth": "pipeline.synth.cli",
    "ingest": "pipeline.ingest",
    "import": "pipeline.importers.cli",
    "viz": "pipeline.viz.cli",
    "grid": "pipeline.classify.cli",
    "calibration-synth": "pipeline.mapping.calibsynth",
    "calibrate": "pipeline.calibrate_cli",
    "mapping-compare": "pipeline.mapping.compare",
    "teleop": "pipeline.teleop.cli",
    "simulate": "pipeline.simulate.cli",
    "play": "pipeline.live.play",
}


def main() -> int:
    return run_commands("python -m pipeline", __doc__ or "", COMMANDS)


if __name__ == "__main__":
    sys.exit(main())
