"""The participant folder contract, re-exported from :mod:`study.schema` (the layer below
pipeline and analysis) for the analysis modules that read it as ``schema.X``."""

from study.schema import *  # noqa: F403
from study.schema import __all__  # noqa: F401
