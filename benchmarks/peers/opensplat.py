"""Peer trainer: OpenSplat (C++ on libtorch), run as a separate program on the CPU.

OpenSplat is AGPL-3.0. It is never vendored, imported or linked: this module only builds it
from a source tree the user provides, writes its input folder, runs the binary and reads the
PLY files it writes. CI never builds or runs it.

Sources (a user clones them; pin these revisions for comparable numbers)::

    git clone https://github.com/pierotofy/OpenSplat            # measured at 15b7e80 (1.1.5)
    git clone -b v3.11.3 --depth 1 https://github.com/nlohmann/json
    git clone -b v1.5.5  --depth 1 https://github.com/jlblancoc/nanoflann
    git clone -b v3.2.0  --depth 1 https://github.com/jarro2783/cxxopts

OpenSplat's CMake downloads the last three at configure time; ``build`` points FetchContent at
the local folders instead and builds fully disconnected. The folders come from the arguments
or from the environment variables ``LHGS_OPENSPLAT_SRC``, ``LHGS_OPENSPLAT_JSON``,
``LHGS_OPENSPLAT_NANOFLANN`` and ``LHGS_OPENSPLAT_CXXOPTS``. The build also needs cmake and
OpenCV's development files (Debian/Ubuntu: ``apt-get install cmake libopencv-dev``), and links
against the libtorch of this environment's torch wheel (``-DGPU_RUNTIME=CPU``). It takes
about 7 minutes on 2 cores and is cached in ``.cache/opensplat/build``.

Usage::

    python benchmarks/peers/opensplat.py build [--src DIR --json DIR --nanoflann DIR --cxxopts DIR]
    lhgs init CAPTURE --out points.ply
    python benchmarks/peers/opensplat.py run CAPTURE --points points.ply --steps 2000 \\
        --save-every 500 --out runs/opensplat/SCENE
    python benchmarks/peers/opensplat.py score CAPTURE --out runs/opensplat/SCENE

``run`` trains with ``--cpu --num-downscales 0 --keep-crs``: full resolution from step 1, and
the output in the capture's own world frame. The output is a graphdeco-layout PLY (see
``read_graphdeco_ply``). OpenSplat learns a background colour but does not save it: render
its Gaussians on black.
"""

from __future__ import annotations

import argparse
import json
import os
import re
import shutil
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import torch

from lhgs.errors import CaptureError
from lhgs.model.ply import read_gaussian_ply

DEFAULT_CACHE = Path(".cache/opensplat")
ENV_DIRS = {
    "source_dir": "LHGS_OPENSPLAT_SRC",
    "json_dir": "LHGS_OPENSPLAT_JSON",
    "nanoflann_dir": "LHGS_OPENSPLAT_NANOFLANN",
    "cxxopts_dir": "LHGS_OPENSPLAT_CXXOPTS",
}
# Flags of every run: CPU, full resolution from the start (no coarse-to-fine schedule, which
# our trainer does not have either), output in the input's coordinate frame.
FAIR_FLAGS = ("--cpu", "--num-downscales", "0", "--keep-crs")
_STEP_LINE = re.compile(r"^Step (\d+):")


# ----------------------------------------------------------------------------- build


def _torch_info() -> tuple[str, Path, str]:
    """(torch version, the wheel's lib/ folder, its CMake prefix path)."""
    return torch.__version__, Path(torch.__file__).parent / "lib", torch.utils.cmake_prefix_path


def _resolve_dir(value: str | Path | None, key: str) -> Path:
    value = value if value is not None else os.environ.get(ENV_DIRS[key])
    if not value:
        raise ValueError(f"{key}: pass it or set {ENV_DIRS[key]} (see this module's docstring)")
    path = Path(value).resolve()
    if not (path / "CMakeLists.txt").is_file():
        raise ValueError(f"{key}: {path} has no CMakeLists.txt")
    return path


def build(source_dir: str | Path | None = None, json_dir: str | Path | None = None,
          nanoflann_dir: str | Path | None = None, cxxopts_dir: str | Path | None = None,
          cache_dir: str | Path = DEFAULT_CACHE, jobs: int | None = None, force: bool = False) -> Path:
    """Build OpenSplat's ``opensplat`` target once; return the path of the binary.

    A binary already in ``cache_dir/build`` is reused when ``build_info.json`` says it was built
    against the torch version installed now (no source folder is needed then); ``force``
    rebuilds. ``jobs`` defaults to the CPU count.
    """
    cache_dir = Path(cache_dir).resolve()
    build_dir = cache_dir / "build"
    binary = build_dir / "opensplat"
    info_path = cache_dir / "build_info.json"
    torch_version, _, prefix = _torch_info()
    if not force and binary.is_file() and info_path.is_file():
        if json.loads(info_path.read_text()).get("torch") == torch_version:
            return binary
    dirs = {key: _resolve_dir(val, key) for key, val in
            (("source_dir", source_dir), ("json_dir", json_dir), ("nanoflann_dir", nanoflann_dir),
             ("cxxopts_dir", cxxopts_dir))}
    build_dir.mkdir(parents=True, exist_ok=True)
    configure = [
        "cmake", "-S", str(dirs["source_dir"]), "-B", str(build_dir),
        f"-DCMAKE_PREFIX_PATH={prefix}", "-DGPU_RUNTIME=CPU", "-DCMAKE_BUILD_TYPE=Release",
        f"-DFETCHCONTENT_SOURCE_DIR_NLOHMANN_JSON={dirs['json_dir']}",
        f"-DFETCHCONTENT_SOURCE_DIR_NANOFLANN={dirs['nanoflann_dir']}",
        f"-DFETCHCONTENT_SOURCE_DIR_CXXOPTS={dirs['cxxopts_dir']}",
        "-DFETCHCONTENT_FULLY_DISCONNECTED=ON",
    ]
    compile_ = ["cmake", "--build", str(build_dir), "--target", "opensplat", "-j", str(jobs or os.cpu_count() or 1)]
    start = time.perf_counter()
    with (cache_dir / "build.log").open("w") as log:
        for cmd in (configure, compile_):
            log.write("$ " + " ".join(cmd) + "\n")
            log.flush()
            if subprocess.run(cmd, stdout=log, stderr=subprocess.STDOUT).returncode != 0:
                raise RuntimeError(f"OpenSplat build failed; see {cache_dir / 'build.log'}")
    if not binary.is_file():
        raise RuntimeError(f"OpenSplat build finished but {binary} is missing")
    info = {"torch": torch_version, "build_s": round(time.perf_counter() - start, 1),
            "sources": {key: str(val) for key, val in dirs.items()}}
    info_path.write_text(json.dumps(info, indent=2) + "\n")
    return binary


# ----------------------------------------------------------------------------- PLY

_PLY_TYPES = {"char": "i1", "int8": "i1", "uchar": "u1", "uint8": "u1", "short": "i2", "int16": "i2",
              "ushort": "u2", "uint16": "u2", "int": "i4", "int32": "i4", "uint": "u4", "uint32": "u4",
              "float": "f4", "float32": "f4", "double": "f8", "float64": "f8"}


def _read_vertices(path: str | Path) -> np.ndarray:
    """The vertex element of a binary little-endian PLY (scalar properties only) as a
    structured array; the vertex element must come first."""
    path = Path(path)
    data = path.read_bytes()
    end = data.find(b"end_header\n")
    if not data.startswith(b"ply") or end < 0:
        raise ValueError(f"{path}: not a PLY file")
    lines = [ln.strip() for ln in data[:end].decode("ascii").splitlines()]
    if "format binary_little_endian 1.0" not in lines:
        raise ValueError(f"{path}: only binary_little_endian PLY is supported")
    fields, count, element = [], None, None
    for ln in lines:
        parts = ln.split()
        if parts[:1] == ["element"]:
            if count is not None and element == "vertex":
                break
            element, count = parts[1], int(parts[2])
            if element != "vertex":
                raise ValueError(f"{path}: the first element is {element!r}, expected 'vertex'")
        elif parts[:1] == ["property"] and element == "vertex":
            if parts[1] == "list" or parts[1] not in _PLY_TYPES:
                raise ValueError(f"{path}: unsupported vertex property {ln!r}")
            fields.append((parts[2], "<" + _PLY_TYPES[parts[1]]))
    if count is None:
        raise ValueError(f"{path}: no vertex element")
    dtype = np.dtype(fields)
    offset = end + len(b"end_header\n")
    if len(data) - offset < count * dtype.itemsize:
        raise ValueError(f"{path}: truncated ({len(data) - offset} bytes for {count} vertices)")
    return np.frombuffer(data, dtype=dtype, count=count, offset=offset)


def read_graphdeco_ply(path: str | Path) -> dict[str, np.ndarray]:
    """Read a graphdeco-layout Gaussian PLY (OpenSplat's and the 3DGS reference's output) into
    activated float32 arrays, through the project's own reader (``lhgs.model.ply``).

    Returns means [N, 3]; quats [N, 4] as (w, x, y, z), normalised; scales [N, 3] (exp of the
    stored log scales); opacities [N] (sigmoid of the stored logits); sh0 [N, 1, 3] (f_dc_0..2);
    shN [N, K, 3] from f_rest_*, which is channel-major: f_rest index = c * K + k.
    """
    try:
        raw = read_gaussian_ply(path)
    except CaptureError as err:
        raise ValueError(f"{path}: not a graphdeco Gaussian PLY ({err.key}: {err.problem})") from None
    activated = {
        "means": raw["means"], "quats": torch.nn.functional.normalize(raw["quats"], dim=-1),
        "scales": torch.exp(raw["scales"]), "opacities": torch.sigmoid(raw["opacities"]),
        "sh0": raw["sh0"], "shN": raw["shN"],
    }
    return {k: v.numpy().astype(np.float32) for k, v in activated.items()}


def _points_layout_ok(path: Path) -> bool:
    """Whether OpenSplat's PLY reader takes this file as is: it ignores the declared types and
    reads binary little endian float x y z, optional float nx ny nz, then uchar red green blue."""
    try:
        names = list(_read_vertices(path).dtype.descr)
    except ValueError:
        return False
    xyz = [("x", "<f4"), ("y", "<f4"), ("z", "<f4")]
    normals = [("nx", "<f4"), ("ny", "<f4"), ("nz", "<f4")]
    rgb = [("red", "|u1"), ("green", "|u1"), ("blue", "|u1")]
    return names in (xyz + rgb, xyz + normals + rgb)


def _write_points(src: Path, dst: Path) -> None:
    """Rewrite any binary point PLY with x y z (+ red green blue) as float x y z uchar red green blue."""
    v = _read_vertices(src)
    out = np.zeros(len(v), dtype=[("x", "<f4"), ("y", "<f4"), ("z", "<f4"), ("red", "u1"), ("green", "u1"),
                                  ("blue", "u1")])
    for key in ("x", "y", "z"):
        out[key] = v[key]
    for key in ("red", "green", "blue"):
        if key in v.dtype.names:
            col = v[key]
            out[key] = np.clip(np.round(col * 255.0), 0, 255) if col.dtype.kind == "f" else np.clip(col, 0, 255)
        else:
            out[key] = 128
    header = (f"ply\nformat binary_little_endian 1.0\nelement vertex {len(out)}\nproperty float x\n"
              "property float y\nproperty float z\nproperty uchar red\nproperty uchar green\n"
              "property uchar blue\nend_header\n")
    dst.write_bytes(header.encode("ascii") + out.tobytes())


# ----------------------------------------------------------------------------- prepare


def _link_or_copy(src: Path, dst: Path) -> None:
    if dst.is_symlink() or dst.exists():
        dst.unlink()
    try:
        dst.symlink_to(src.resolve())
    except OSError:
        shutil.copy2(src, dst)


def prepare(capture_dir: str | Path, points_ply: str | Path, out_dir: str | Path) -> Path:
    """Write a nerfstudio folder for OpenSplat with only the capture's train frames; return it.

    Images are symlinked (copied where links fail) as ``images/NNNN.ext`` with NNNN the frame's
    capture index: OpenSplat sorts frames by file path. Poses are the device poses (OpenGL
    camera-to-world, as in the capture); intrinsics are written per frame. The initial points
    are linked as ``points.ply`` when OpenSplat reads their layout as is (``lhgs init``'s x y z
    nx ny nz red green blue is such a layout), else rewritten as x y z red green blue.
    """
    try:
        from lhgs.data.capture import Capture
    except ImportError:  # run as a script from a checkout without lhgs installed
        sys.path.insert(0, str(Path(__file__).resolve().parents[2]))
        from lhgs.data.capture import Capture

    capture = Capture.load(capture_dir)
    out = Path(out_dir)
    (out / "images").mkdir(parents=True, exist_ok=True)
    frames = []
    for i in capture.train_indices:
        f = capture.frames[i]
        name = f"images/{i:04d}{f.image_path.suffix.lower()}"
        _link_or_copy(f.image_path, out / name)
        k = f.intrinsics
        entry = {"file_path": name, "transform_matrix": np.asarray(f.c2w_gl, dtype=float).tolist(),
                 "w": k.width, "h": k.height, "fl_x": k.fx, "fl_y": k.fy, "cx": k.cx, "cy": k.cy}
        if k.camera_model == "OPENCV":
            entry.update(zip(("k1", "k2", "p1", "p2"), k.distortion))
        frames.append(entry)
    if not frames:
        raise ValueError(f"{capture_dir}: no train frames")
    points_ply, points_dst = Path(points_ply), out / "points.ply"
    if _points_layout_ok(points_ply):
        _link_or_copy(points_ply, points_dst)
    else:
        if points_dst.is_symlink() or points_dst.exists():
            points_dst.unlink()
        _write_points(points_ply, points_dst)
    models = {capture.frames[i].intrinsics.camera_model for i in capture.train_indices}
    transforms = {"camera_model": "OPENCV" if "OPENCV" in models else "PINHOLE",
                  "ply_file_path": "points.ply", "frames": frames}
    (out / "transforms.json").write_text(json.dumps(transforms, indent=1) + "\n")
    return out


# ----------------------------------------------------------------------------- run


def run(binary: str | Path, folder: str | Path, steps: int, save_every: int, out_dir: str | Path,
        threads: int | None = None, timeout_s: float | None = None) -> list[dict]:
    """Train OpenSplat on a ``prepare``d folder; return [{step, wall_s, ply}] of its checkpoints.

    Timing: ``wall_s`` is the time from the process start (just before ``Popen``) to the moment
    the checkpoint file ``splat_STEP.ply`` appears in ``out_dir`` (the output folder is polled
    every 5 ms; the file is created when the save starts, right after that step's optimizer
    update). It therefore includes OpenSplat's startup (libtorch load, image decoding, the
    k-nearest-neighbour scale init) and the writing of earlier checkpoints. ``checkpoints.json``
    also records that startup separately: every stdout ``Step N:`` line (printed each step on
    the CPU, after the backward pass) is timestamped, ``ms_per_step`` is the mean interval
    between the first and last of them, and ``startup_s`` is the time of the ``Step 1`` line
    (so it includes step 1's forward and backward pass, ~0.3 s of it at 160x120). The final
    ``splat.ply`` is listed only when ``steps`` is not a multiple of ``save_every``. ``threads``
    sets OMP_NUM_THREADS (libtorch's intra-op threads). Its stdout, each line prefixed with
    seconds since the start, goes to ``out_dir/opensplat.log``.
    """
    binary, folder, out = Path(binary).resolve(), Path(folder).resolve(), Path(out_dir).resolve()
    out.mkdir(parents=True, exist_ok=True)
    for old in out.glob("splat*.ply"):
        old.unlink()
    _, torch_lib, _ = _torch_info()
    env = dict(os.environ)
    env["LD_LIBRARY_PATH"] = os.pathsep.join(p for p in (str(torch_lib), env.get("LD_LIBRARY_PATH", "")) if p)
    if threads:
        env["OMP_NUM_THREADS"] = str(threads)
    cmd = [str(binary), str(folder), "-o", str(out / "splat.ply"), "-n", str(steps), "-s", str(save_every), *FAIR_FLAGS]
    pending = [s for s in range(save_every, steps + 1, save_every)] if save_every > 0 else []
    step_times: dict[int, float] = {}
    checkpoints: list[dict] = []

    t0 = time.perf_counter()
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, bufsize=1, env=env)
    log_lines: list[str] = []

    def read_stdout() -> None:
        assert proc.stdout is not None
        with (out / "opensplat.log").open("w") as log:
            for line in proc.stdout:
                now = time.perf_counter() - t0
                log_lines.append(line)
                log.write(f"{now:10.4f} {line}")
                log.flush()
                if m := _STEP_LINE.match(line):
                    step_times[int(m.group(1))] = now

    reader = threading.Thread(target=read_stdout, daemon=True)
    reader.start()
    try:
        while True:
            done = proc.poll() is not None
            now = time.perf_counter() - t0
            while pending and (out / f"splat_{pending[0]}.ply").exists():
                checkpoints.append({"step": pending[0], "wall_s": round(now, 4),
                                    "ply": str(out / f"splat_{pending[0]}.ply")})
                pending.pop(0)
            if done:
                break
            if timeout_s is not None and now > timeout_s:
                proc.kill()
                raise TimeoutError(f"OpenSplat ran past {timeout_s} s")
            time.sleep(0.005)
    finally:
        if proc.poll() is None:
            proc.kill()
        proc.wait()
        reader.join(timeout=10)
    total_s = time.perf_counter() - t0
    if proc.returncode != 0:
        tail = "".join(log_lines[-20:])
        raise RuntimeError(f"OpenSplat exited with {proc.returncode}; see {out / 'opensplat.log'}\n{tail}")
    if steps % max(save_every, 1) or save_every <= 0:
        checkpoints.append({"step": steps, "wall_s": round(total_s, 4), "ply": str(out / "splat.ply")})
    ms_per_step = startup_s = None
    if len(step_times) >= 2:
        first, last = min(step_times), max(step_times)
        per = (step_times[last] - step_times[first]) / (last - first)
        ms_per_step, startup_s = round(per * 1000.0, 2), round(step_times[first], 4)
    record = {
        "peer": "opensplat", "command": cmd[:1] + ["FOLDER"] + cmd[2:], "folder": str(folder),
        "steps": steps, "save_every": save_every, "threads": threads,
        "timing": "wall_s: process start to checkpoint file appearance "
                  "(includes startup_s, the time to the Step 1 line)",
        "startup_s": startup_s, "ms_per_step": ms_per_step, "total_s": round(total_s, 4),
        "checkpoints": checkpoints,
    }
    (out / "checkpoints.json").write_text(json.dumps(record, indent=2) + "\n")
    return checkpoints


# ----------------------------------------------------------------------------- score


def score(capture_dir: str | Path, run_dir: str | Path, max_width: int = 160) -> Path:
    """Score every checkpoint of a ``run`` on the capture's test views; write ``curve.csv``; return it.

    The Gaussians are rendered on black at the test views' device poses (OpenSplat refines no
    pose and no tone) by the shared renderer, written as predictions and scored by
    ``lhgs.eval.score.score_views``, the path every lhgs method is scored by. ``curve.csv``
    has the columns of a run's own curve: ``train_s`` is the checkpoint's ``wall_s`` less
    OpenSplat's ``startup_s`` (lhgs's ``train_s`` likewise leaves out the init and loading).
    Gaussians with a non-finite value (OpenSplat leaves a few NaN ones) are dropped before
    rendering and counted in ``n_nonfinite_dropped``; ``n_gaussians`` counts the rest.
    """
    from lhgs.context.render import Needs
    from lhgs.data.capture import Capture
    from lhgs.data.views import load_scene
    from lhgs.eval.metrics.lpips import Unavailable
    from lhgs.eval.predictions import write_predictions
    from lhgs.eval.score import score_views
    from lhgs.model.gaussians import GaussianModel, OptimConfig, sh_degree_of
    from lhgs.pose.off import NoPose
    from lhgs.registry import get
    from lhgs.tone.off import NoTone

    capture, run_dir = Capture.load(capture_dir), Path(run_dir)
    record = json.loads((run_dir / "checkpoints.json").read_text())
    test = load_scene(capture, max_width, Needs()).test
    pose, tone = NoPose().build(len(test.frame_ids)), NoTone().build(len(test.frame_ids))
    rows = []
    for ck in record["checkpoints"]:
        params = {k: v.float() for k, v in read_gaussian_ply(ck["ply"]).items()}
        finite = torch.stack([v.reshape(len(v), -1).isfinite().all(dim=1) for v in params.values()]).all(dim=0)
        params = {k: v[finite].contiguous() for k, v in params.items()}  # OpenSplat can leave NaN Gaussians
        model = GaussianModel(params, OptimConfig(), 1.0, sh_degree_of(params["shN"]))
        folder = run_dir / "predictions" / f"{ck['step']:06d}"
        write_predictions(folder, test.frame_ids, model, test.cameras, pose, tone, get("backend", "cpu")(),
                          model.sh_degree)
        scores = score_views(capture, folder, Unavailable("not needed for the curve"))
        rows.append((ck["wall_s"] - (record["startup_s"] or 0.0), ck["step"], len(model), scores["psnr"],
                     scores["ssim"], int((~finite).sum())))
    out = run_dir / "curve.csv"
    lines = ["train_s,step,n_gaussians,psnr,ssim,n_nonfinite_dropped"]
    lines += [f"{t:.4f},{step},{n},{p:.4f},{q:.4f},{bad}" for t, step, n, p, q, bad in rows]
    out.write_text("\n".join(lines) + "\n")
    return out


# ----------------------------------------------------------------------------- CLI


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="opensplat.py", description=__doc__.split("\n\n")[0])
    sub = parser.add_subparsers(dest="cmd", required=True)
    b = sub.add_parser("build", help="build OpenSplat once (cached)")
    b.add_argument("--src", help=f"OpenSplat source (or ${ENV_DIRS['source_dir']})")
    b.add_argument("--json", help=f"nlohmann/json v3.11.3 source (or ${ENV_DIRS['json_dir']})")
    b.add_argument("--nanoflann", help=f"nanoflann v1.5.5 source (or ${ENV_DIRS['nanoflann_dir']})")
    b.add_argument("--cxxopts", help=f"cxxopts v3.2.0 source (or ${ENV_DIRS['cxxopts_dir']})")
    b.add_argument("--cache-dir", type=Path, default=DEFAULT_CACHE)
    b.add_argument("--jobs", type=int)
    b.add_argument("--force", action="store_true", help="rebuild even if a cached binary exists")
    r = sub.add_parser("run", help="prepare a capture's train frames and train OpenSplat on them")
    r.add_argument("capture", type=Path)
    r.add_argument("--points", type=Path, required=True, help="initial points PLY (from `lhgs init`)")
    r.add_argument("--steps", type=int, default=2000)
    r.add_argument("--save-every", type=int, default=500)
    r.add_argument("--out", type=Path, required=True)
    r.add_argument("--threads", type=int)
    r.add_argument("--binary", type=Path, help="default: the cached build (built if missing)")
    r.add_argument("--cache-dir", type=Path, default=DEFAULT_CACHE)
    c = sub.add_parser("score", help="score a run's checkpoints on the capture's test views (curve.csv)")
    c.add_argument("capture", type=Path)
    c.add_argument("--out", type=Path, required=True, help="the folder given to run --out")
    c.add_argument("--max-width", type=int, default=160)
    args = parser.parse_args(argv)
    if args.cmd == "build":
        print(build(args.src, args.json, args.nanoflann, args.cxxopts, args.cache_dir, args.jobs, args.force))
        return 0
    if args.cmd == "score":
        print(score(args.capture, args.out, args.max_width))
        return 0
    binary = args.binary or build(cache_dir=args.cache_dir)
    folder = prepare(args.capture, args.points, args.out / "input")
    for ck in run(binary, folder, args.steps, args.save_every, args.out, threads=args.threads):
        print(f"step {ck['step']:>6}  {ck['wall_s']:9.3f} s  {ck['ply']}")
    print(json.loads((args.out / "checkpoints.json").read_text())["ms_per_step"], "ms/step")
    return 0


if __name__ == "__main__":
    sys.exit(main())
