"""Atomic writes, re-exported from :mod:`study.atomic` (the layer below pipeline and
analysis): a temporary file in the target's folder, then ``os.replace``."""

from study.atomic import atomic_dir, atomic_path, write_json

__all__ = ["atomic_dir", "atomic_path", "write_json"]
