"""Folders that a generator owns: the files it wrote last time are listed in its manifest.

A generator (``synth``, ``calibration-synth``) writes exactly the files of this run: before
writing it checks that the folder holds only files its previous manifest lists (anything else
may be someone's recording, so it stops instead of deleting it), and afterwards it removes the
previous run's files that this run did not write again, so that a glob of the folder is
exactly the new manifest.
"""

from __future__ import annotations

from pathlib import Path

from study.errors import UserError
from study.jsonio import read_json
from study.outputs import listing

#: chunk compression of generated episodes. lz4 rather than MCAP's default zstd: on a
#: 697-frame synthetic episode (512 x 424 depth) zstd wrote in 3.8-4.1 s and read back in
#: 2.1-2.3 s, lz4 in 1.4-1.8 s and 1.3-1.4 s, for 226 MB against 149 MB (uncompressed:
#: 304 MB). The bytes a reader decodes are the same either way.
GENERATED_COMPRESSION = "lz4"


def previous_files(out: Path, manifest: str, list_key: str | tuple[str, ...]) -> set[str]:
    """Names of the ``*.mcap`` files in ``out``, after checking its manifest lists them all
    (under ``list_key``, or any of several keys; a key the manifest lacks lists nothing)."""
    present = {p.name for p in out.glob("[!.]*.mcap")}
    listed: set[str] = set()
    path = out / manifest
    if path.is_file():
        try:
            doc = read_json(path)
            keys = (list_key,) if isinstance(list_key, str) else list_key
            listed = {str(e["file"]) for k in keys for e in doc.get(k, [])}
        except (UserError, ValueError, KeyError, TypeError, AttributeError):
            raise UserError(f"{path}: unreadable manifest; remove the folder {out} or choose "
                            "another --out") from None
    foreign = sorted(present - listed)
    if foreign:
        raise UserError(f"{out}: holds episodes this generator did not write "
                        f"({listing(foreign)}); choose another --out (your own "
                        "recordings belong in dataset/recordings/)")
    return present


def remove_stale(out: Path, before: set[str], written: set[str]) -> list[str]:
    """Delete the files of ``before`` that this run did not write; returns their names."""
    stale = sorted(before - written)
    for name in stale:
        (out / name).unlink(missing_ok=True)
    return stale
