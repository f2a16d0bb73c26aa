"""Atomic writes, re-exported from :mod:`study.atomic` (the layer below pipeline and
analysis): a temporary file in the target's folder, then ``os.replace``.

Deprecated second name: import :mod:`study.atomic`. Kept only while pipeline/live/*,
pipeline/teleop/cli.py, pipeline/teleop/sources.py and bench/live.py still import it."""

from study.atomic import atomic_dir, atomic_path, write_json

__all__ = ["atomic_dir", "atomic_path", "write_json"]
