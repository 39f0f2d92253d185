"""On-disk cache of initializations: one computation per (capture, init config), shared by every
run that needs it.

Key: the entry name, ``lhgs.config.config_hash`` of its config, the numerics mode's tag (an
init computed for one instruction set is not another's, ``lhgs.numerics``), and the capture's
quick fingerprint (``lhgs.data.fingerprint``: sizes and modification times, a few milliseconds a
lookup).
Location: ``$LHGS_CACHE_DIR`` if set, else ``<capture>/.lhgs_cache``; ``cache_dir`` overrides both.
"""

from __future__ import annotations

import json
import os
import time
from pathlib import Path

import numpy as np

from lhgs import numerics
from lhgs.config import config_hash, to_dict
from lhgs.data.capture import Capture
from lhgs.data.fingerprint import capture_fingerprint
from lhgs.init.base import InitResult, PointCloud

CACHE_ENV = "LHGS_CACHE_DIR"
_ARRAYS = ("means", "colors", "normals", "plane_ids", "frame_ids")


def default_cache_dir(capture: Capture) -> Path:
    return Path(os.environ[CACHE_ENV]) if os.environ.get(CACHE_ENV) else capture.root / ".lhgs_cache"


def cache_path(capture: Capture, config: object, cache_dir: Path | None = None) -> Path:
    name = type(config).registry_name  # set by @register
    folder = Path(cache_dir) if cache_dir is not None else default_cache_dir(capture)
    return folder / "init" / f"{name}-{config_hash(config)}-{numerics.tag()}-{capture_fingerprint(capture)}.npz"


def load_or_run(capture: Capture, config: object, cache_dir: Path | None = None) -> tuple[InitResult, bool]:
    """The init ``config`` of ``capture``, from the cache when present; and whether it was a hit.

    A miss runs the init, records its wall time in ``stats["time_s"]`` if the init did not, and
    stores the result (written to a temporary name and renamed, so readers never see half a file).
    """
    path = cache_path(capture, config, cache_dir)
    if path.is_file():
        return read_result(path), True
    start = time.perf_counter()
    result = config.run(capture)
    result.stats.setdefault("time_s", time.perf_counter() - start)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(".tmp.npz")
    write_result(tmp, result, {"init": type(config).registry_name, "config": to_dict(config)})
    tmp.replace(path)
    return result, False


def write_result(path: Path, result: InitResult, meta: dict) -> None:
    arrays = {k: getattr(result.points, k) for k in _ARRAYS if getattr(result.points, k) is not None}
    if result.viewmats is not None:
        arrays["viewmats"] = result.viewmats
    header = json.dumps({"stats": result.stats, **meta})
    np.savez(path, header=np.array(header), **arrays)


def read_result(path: Path) -> InitResult:
    with np.load(path, allow_pickle=False) as data:
        header = json.loads(str(data["header"]))
        points = PointCloud(**{k: data[k] for k in _ARRAYS if k in data})
        viewmats = data["viewmats"] if "viewmats" in data else None
    return InitResult(points, viewmats, header["stats"])
