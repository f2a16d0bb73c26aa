"""``python -m analysis <stage>``: participant data, study statistics, figures and report."""

from __future__ import annotations

import sys

from pipeline.cli import run_commands

# stage name -> module defining add_arguments(parser) and run(args)
COMMANDS: dict[str, str] = {
    "participant": "analysis.participants",
    "stats": "analysis.stats",
    "power": "analysis.power",
    "figures": "analysis.figures",
    "report": "analysis.report",
}


def main() -> int:
    return run_commands("python -m analysis", __doc__ or "", COMMANDS)


if __name__ == "__main__":
    sys.exit(main())
