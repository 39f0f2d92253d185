"""A capture's two identities (lhgs.data.fingerprint): the quick fingerprint follows the files'
modification times, the digest only their bytes."""

from __future__ import annotations

import os
import shutil

from lhgs.data.capture import Capture
from lhgs.data.fingerprint import capture_digest, capture_fingerprint
from tests.fixtures.capture_factory import make_capture


def _touch_later(path) -> None:
    st = path.stat()
    os.utime(path, ns=(st.st_atime_ns, st.st_mtime_ns + 10**9))


def test_same_bytes_written_again_keep_the_digest_but_not_the_fingerprint(tmp_path):
    capture = Capture.load(make_capture(tmp_path / "room"))
    digest, fingerprint = capture_digest(capture), capture_fingerprint(capture)
    image = capture.frames[3].image_path
    image.write_bytes(image.read_bytes())
    _touch_later(image)
    assert capture_digest(capture) == digest
    assert capture_fingerprint(capture) != fingerprint


def test_one_changed_byte_of_a_map_changes_both(tmp_path):
    capture = Capture.load(make_capture(tmp_path / "room", with_maps=True))
    digest, fingerprint = capture_digest(capture), capture_fingerprint(capture)
    path = next(iter(capture.frames[0].maps.values()))
    data = bytearray(path.read_bytes())
    data[-1] ^= 1
    path.write_bytes(bytes(data))
    _touch_later(path)
    assert capture_digest(capture) != digest
    assert capture_fingerprint(capture) != fingerprint


def test_the_digest_does_not_depend_on_where_the_capture_lies(tmp_path):
    capture = Capture.load(make_capture(tmp_path / "room"))
    moved = Capture.load(shutil.copytree(tmp_path / "room", tmp_path / "elsewhere" / "room"))
    assert capture_digest(moved) == capture_digest(capture)
