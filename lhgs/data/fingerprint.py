"""Two identities of a capture: a quick one for caches, an exact one for provenance.

Both start from the bytes of ``transforms.json`` and walk every file a frame references (its
image and maps) in frame order, naming each by its path relative to the capture.

- ``capture_fingerprint`` adds each file's size and modification time: a lookup costs a few
  milliseconds whatever the capture's size. Rewriting a file with the same bytes changes it, so a
  cache keyed by it misses once, which is safe.
- ``capture_digest`` adds each file's bytes. A capture regenerated with the same content (the
  built-in generator is deterministic) keeps its digest, so a run's id and the ``capture_digest``
  in its results say which data it trained on, not when the files were written. It reads the whole
  capture once (about 2 GB/s of SHA-256; the files were just read to train on).
"""

from __future__ import annotations

import hashlib
from collections.abc import Callable, Iterator
from pathlib import Path

from lhgs.data.capture import TRANSFORMS, Capture

_BLOCK_BYTES = 1 << 20


def capture_fingerprint(capture: Capture) -> str:
    """16 hex digits from the files' names, sizes and modification times."""
    def stamp(path: Path) -> Iterator[bytes]:
        st = path.stat()
        yield f"{st.st_size}:{st.st_mtime_ns}".encode()
    return _walk(capture, stamp)


def capture_digest(capture: Capture) -> str:
    """16 hex digits from the files' names and bytes."""
    def content(path: Path) -> Iterator[bytes]:
        with path.open("rb") as handle:
            while block := handle.read(_BLOCK_BYTES):
                yield block
    return _walk(capture, content)


def _walk(capture: Capture, describe: Callable[[Path], Iterator[bytes]]) -> str:
    digest = hashlib.sha256((capture.root / TRANSFORMS).read_bytes())
    for frame in capture.frames:
        for path in (frame.image_path, *frame.maps.values()):
            digest.update(f"{path.relative_to(capture.root)}:".encode())
            for chunk in describe(path):
                digest.update(chunk)
            digest.update(b";")
    return digest.hexdigest()[:16]
