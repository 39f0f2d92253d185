"""Whole-file writes that never leave a half-written file, and append-only CSV logs.

A reader (a sweep deciding what to skip, a table builder) sees either the old file or the new
one: bytes go to a temporary file in the same directory (a rename is atomic only within one
file system), are flushed and fsynced, and then replace the target with ``os.replace``.
"""

from __future__ import annotations

import contextlib
import csv
import json
import math
import os
import tempfile
from collections.abc import Iterator
from pathlib import Path
from typing import IO, Any


@contextlib.contextmanager
def atomic_writer(path: str | Path) -> Iterator[IO[bytes]]:
    """Binary file handle whose contents replace ``path`` only if the block exits normally."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "wb") as fh:
            yield fh
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(tmp)
        raise
    _fsync_dir(path.parent)


def _fsync_dir(folder: Path) -> None:
    # Makes the rename itself durable; not every platform can open a directory.
    with contextlib.suppress(OSError):
        fd = os.open(folder, os.O_RDONLY)
        try:
            os.fsync(fd)
        finally:
            os.close(fd)


def write_bytes_atomic(path: str | Path, data: bytes) -> None:
    with atomic_writer(path) as fh:
        fh.write(data)


def write_text_atomic(path: str | Path, text: str) -> None:
    write_bytes_atomic(path, text.encode("utf-8"))


def find_non_finite(obj: Any, where: str = "") -> str | None:
    """Key path (``a.b[2].c``) of the first NaN or infinite float in ``obj``, or None.

    Walks dicts, lists and tuples in order; the root itself is reported as ``<root>``.
    """
    if isinstance(obj, float):
        return None if math.isfinite(obj) else (where or "<root>")
    if isinstance(obj, dict):
        for key, value in obj.items():
            found = find_non_finite(value, f"{where}.{key}" if where else str(key))
            if found is not None:
                return found
    elif isinstance(obj, (list, tuple)):
        for i, value in enumerate(obj):
            found = find_non_finite(value, f"{where}[{i}]")
            if found is not None:
                return found
    return None


def to_json_text(obj: Any, path: str | Path = "<json>") -> str:
    """Indented JSON of ``obj``; raises ValueError naming the key path of a non-finite float.

    JSON has no NaN: ``json.dumps`` would write the non-standard token ``NaN``, which a strict
    reader rejects and which a mean over results would silently propagate.
    """
    bad = find_non_finite(obj)
    if bad is not None:
        raise ValueError(f"{path}: {bad} is not finite; refusing to write NaN or infinity")
    return json.dumps(obj, indent=2, allow_nan=False) + "\n"


def write_json_atomic(path: str | Path, obj: Any) -> None:
    write_text_atomic(path, to_json_text(obj, path))


def read_csv_header(path: str | Path) -> list[str] | None:
    """The header row of a CSV file, or None if the file is absent or empty."""
    path = Path(path)
    if not path.exists():
        return None
    with path.open(newline="", encoding="utf-8") as fh:
        return next(csv.reader(fh), None)


def append_csv_row(path: str | Path, header: list[str], row: dict[str, Any]) -> None:
    """Append ``row`` under ``header``, writing the header first if the file is new.

    Raises ValueError if the file's header differs from ``header`` or the row's keys are not
    exactly the header's names, so that columns never shift silently. Each row is flushed, so
    a crashed run keeps every row it logged.
    """
    path = Path(path)
    if len(header) != len(set(header)):
        raise ValueError(f"{path}: header {list(header)} repeats a column name")
    if set(row) != set(header):
        missing, extra = sorted(set(header) - set(row)), sorted(set(row) - set(header))
        raise ValueError(f"{path}: row keys do not match the header (missing {missing}, unexpected {extra})")
    existing = read_csv_header(path)
    if existing is not None and existing != list(header):
        raise ValueError(f"{path}: header is {existing}, the row was written for {list(header)}")
    path.parent.mkdir(parents=True, exist_ok=True)
    with path.open("a", newline="", encoding="utf-8") as fh:
        writer = csv.writer(fh)
        if existing is None:
            writer.writerow(header)
        writer.writerow([row[name] for name in header])
        fh.flush()
