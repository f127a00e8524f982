"""HDF5 files at the lowest level: atomic writes, the common root attributes, opening.

This package is the only user of h5py. Every file has root attributes
``kind``, ``schema_version``, ``config`` (normalised YAML),
``quadswarm_version``, ``created`` (ISO 8601) and ``elapsed_s``; the rest
depends on ``kind`` (see README). A file is written under a temporary name and
renamed when complete, so a file at its final name is always complete.
"""

from __future__ import annotations

import contextlib
import datetime as _dt
import os
from collections.abc import Iterator
from pathlib import Path

import h5py

from quadswarm_cli.errors import ResultFileError

#: the kinds of result file
FILE_KINDS = ("simulate", "tune", "swarm")


def now_iso() -> str:
    """Current UTC time, ISO 8601 with seconds."""
    return _dt.datetime.now(_dt.UTC).isoformat(timespec="seconds")


@contextlib.contextmanager
def atomic_h5(path: str | Path) -> Iterator[h5py.File]:
    """Open ``<path>.tmp`` for writing; rename to ``path`` only if the block succeeds."""
    final = Path(path)
    final.parent.mkdir(parents=True, exist_ok=True)
    tmp = final.with_name(final.name + ".tmp")
    try:
        with h5py.File(tmp, "w") as f:
            yield f
        os.replace(tmp, final)
    finally:
        if tmp.exists():
            tmp.unlink()


def open_h5(path: str | Path, kinds: tuple[str, ...] = FILE_KINDS, partial_ok: bool = False):
    """Open a quadswarm result file for reading (``h5py.File``), checking it is one of
    ``kinds``.

    Raises :class:`ResultFileError` (exit 2) for a missing, unreadable,
    foreign, partial or wrong-kind file.
    """
    p = Path(path)
    if not p.is_file():
        raise ResultFileError(f"{p}: no such file")
    if p.name.endswith(".partial") and not partial_ok:
        raise ResultFileError(f"{p}: a partial (unfinished) run; resume it or pass --partial")
    try:
        f = h5py.File(p, "r")
    except OSError as exc:
        raise ResultFileError(f"{p}: not a readable HDF5 file ({exc})") from None
    kind = f.attrs.get("kind")
    if kind is None or "quadswarm_version" not in f.attrs:
        f.close()
        raise ResultFileError(f"{p}: not a quadswarm result file (no 'kind' attribute)")
    kind = str(kind)
    if kind not in kinds:
        f.close()
        raise ResultFileError(f"{p}: kind {kind!r}, expected one of {', '.join(kinds)}")
    if f.attrs.get("partial", False) and not partial_ok:
        f.close()
        raise ResultFileError(f"{p}: marked partial (unfinished); pass --partial to read it")
    return f
