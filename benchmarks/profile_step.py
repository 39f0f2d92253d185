"""Where a training step's time goes: each compiled kernel, Adam, the matrix products, and the
many small ATen ops between them (torch.profiler), on ``bench_train``'s workload.

    python benchmarks/profile_step.py [METHOD ...] [--steps 60] [--set fused_losses=true ...]

The workload is ``bench_train``'s: playroom's scaffold at 50k Gaussians, 160x120, the strategy's
refine events moved past the run. The first run compiles and warms; a second, unprofiled run
gives the step's stages (the loop's stopwatch); a third is profiled from its sixth step on, so
the setup before the loop stays out. Figures are milliseconds per profiled step of self CPU time
(an op's own time, without the ops it calls); they add up to the profiled step, which is slower
than the plain one by the profiler's cost per recorded op (a few microseconds each), most of it
in the rows of many small ops and of Python between them.
"""

from __future__ import annotations

import argparse
import tempfile
from collections import defaultdict
from pathlib import Path

# Compiled kernels, by the name of their autograd function (the backward adds "Backward").
KERNELS = {
    "_RasterizeToPixelsCPU": "raster",
    "_ShColors": "SH colours",
    "_CameraNormals": "camera normals",
    "_ProjectPinholeCPU": "projection",
    "_FusedPhotometric": "photometric term (fused)",
    "_NormalCos": "normal_cos term (fused)",
    "_NormalSmooth": "normal_smooth term (fused)",
    "_DepthNormal": "depth_normal term (fused)",
}
ADAM = ("aten::_fused_adam_", "Optimizer.step#Adam.step", "Optimizer.zero_grad#Adam.zero_grad",
        "Optimizer.step#VisibleAdam.step", "Optimizer.zero_grad#VisibleAdam.zero_grad")
MATMUL = ("aten::mm", "aten::bmm", "aten::addmm")
WARM_STEPS = 5  # steps before the profiler records (its wait and warm-up)
SMALL_OPS = "other ATen ops"


class _ProfilerSteps:
    """The loop's progress hook, used to advance the profiler's schedule once a step."""

    def __init__(self, profiler):
        self.profiler = profiler

    def update(self, *_args) -> None:
        self.profiler.step()


def profile(capture, method: str, steps: int, overrides: tuple[str, ...] = ()) -> dict:
    import torch

    from bench_train import step_config
    from lhgs.train.loop import train

    cfg = step_config(method, "cpu", steps, overrides)
    train(capture, cfg)  # compile, warm caches
    plain = train(capture, cfg)
    active = steps - WARM_STEPS
    schedule = torch.profiler.schedule(wait=1, warmup=WARM_STEPS - 1, active=active)
    with torch.profiler.profile(activities=[torch.profiler.ProfilerActivity.CPU], schedule=schedule) as prof:
        train(capture, cfg, progress=_ProfilerSteps(prof))
    rows: dict[str, float] = defaultdict(float)
    small_calls, profiled_ms = 0, 0.0
    for event in prof.key_averages():
        row = _row(event.key)
        rows[row] += event.self_cpu_time_total / 1e3 / active
        if row == SMALL_OPS:
            small_calls += event.count
        if event.key.startswith("ProfilerStep"):
            profiled_ms = event.cpu_time_total / 1e3 / active
    rows[f"other ATen ops ({small_calls / active:.0f} calls a step)"] = rows.pop(SMALL_OPS, 0.0)
    return {"wall_ms": 1e3 * plain.train_s / steps, "profiled_ms": profiled_ms,
            "stages": {k: 1e3 * v / steps for k, v in plain.stage_s.items()}, "rows": dict(rows)}


def _row(key: str) -> str:
    """The table row of a profiler event's name."""
    base = key.removesuffix("Backward")
    if key.startswith("ProfilerStep"):  # the step's own range: its self time runs between the ops
        return "Python between the ops (the loop, the modules, the profiler's own cost)"
    if base in KERNELS:
        return f"{KERNELS[base]} {'backward' if base != key else 'forward'}"
    if key in ADAM:
        return "Adam (fused or visible-only kernel and Python step)"
    if key in MATMUL:
        return "matrix products (SSIM's band matrices, 4x4 poses)"
    if key.startswith("aten::"):
        return SMALL_OPS
    return "autograd engine and other ranges"


def markdown(method: str, found: dict) -> str:
    stages = ", ".join(f"{k} {v:.1f}" for k, v in found["stages"].items())
    lines = [f"### {method}: {found['wall_ms']:.1f} ms a step ({stages}); {found['profiled_ms']:.1f} ms profiled",
             "", "| where | ms a profiled step | share |", "|---|---|---|"]
    for name, ms in sorted(found["rows"].items(), key=lambda kv: -kv[1]):
        lines.append(f"| {name} | {ms:.2f} | {100 * ms / found['profiled_ms']:.0f} % |")
    return "\n".join(lines)


if __name__ == "__main__":
    from lhgs import numerics_mkl

    numerics_mkl.restart_with_intel_path()  # as the CLI does: MKL's one code path on every CPU
    parser = argparse.ArgumentParser(description="Per-kernel and per-kind profile of a training step.")
    parser.add_argument("methods", nargs="*", default=["3dgs", "lighthousegs"], metavar="METHOD")
    parser.add_argument("--steps", type=int, default=60, help=f"steps a run (more than {WARM_STEPS})")
    parser.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
                        help="a config override of every profiled run (as lhgs train --set)")
    args = parser.parse_args()
    if args.steps <= WARM_STEPS:
        parser.error(f"--steps {args.steps}: must exceed the {WARM_STEPS} steps before recording")
    from lhgs import numerics

    numerics.apply_runtime()
    from bench_train import bench_capture

    with tempfile.TemporaryDirectory() as folder:
        capture = bench_capture(Path(folder))
        for method in args.methods:
            print(markdown(method, profile(capture, method, args.steps, tuple(args.overrides))), "\n", flush=True)
