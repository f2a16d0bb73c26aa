"""Import real recordings (ROS 1/2 bags, Azure Kinect .mkv, body-tracker files) as episodes.

One module per job: :mod:`depth` decodes depth images as drivers publish them,
:mod:`bags` finds topics in a bag, :mod:`mkv` reads Azure Kinect recordings,
:mod:`joints` holds the joint tables, :mod:`bodies` reads the body sources, :mod:`matching`
pairs body frames and labels with depth frames by stamp, :mod:`assemble` builds the episode
and writes it with :func:`pipeline.episode.write_episode`, :mod:`cli` is ``python -m pipeline
import``. See docs/episode-format.md, "Bringing your own recordings".
"""

from study.errors import UserError


class ImportFailure(UserError):
    """A recording that cannot be imported (one line: what, where, what was expected)."""


__all__ = ["ImportFailure"]
