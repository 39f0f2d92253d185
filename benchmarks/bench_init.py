"""Initializations on the five synthetic rooms (default priors, 48 frames at 160x120): time per
init, with accuracy and completeness in ``extra_info``.

    pytest benchmarks/bench_init.py --benchmark-only [-k plane_scaffold]
    python benchmarks/bench_init.py [--ideal] [--seed N] [INIT ...]  # a Markdown table of the quality figures

``--ideal`` uses ``SynthConfig.ideal()`` (exact priors, no drift) in scenes of their own;
``--seed N`` the generator's seed N (other sweep jitter, drift and prior errors; 0 is the default).

Every registered init entry is benchmarked, so entries added later join without edits.
Scenes are generated once into ``$LHGS_BENCH_SCENES`` (default: a temporary folder).
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import tempfile
import time
from pathlib import Path

import pytest

from lhgs.data.capture import Capture
from lhgs.init.quality import init_quality
from lhgs.registry import entries
from lhgs.synth import SCENES, SynthConfig, generate

SCENE_NAMES = tuple(SCENES)
INIT_NAMES = tuple(sorted(entries("init")))


def scene_root(ideal: bool = False, seed: int = 0) -> Path:
    root = os.environ.get("LHGS_BENCH_SCENES")
    base = Path(root) if root else Path(tempfile.gettempdir()) / "lhgs_bench_scenes"
    base = base / f"seed{seed}" if seed else base
    return base / "ideal" if ideal else base


def load_scene(name: str, ideal: bool = False, seed: int = 0) -> Capture:
    folder = scene_root(ideal, seed) / name
    if not (folder / "transforms.json").is_file():
        config = SynthConfig.ideal() if ideal else SynthConfig()
        generate(name, scene_root(ideal, seed), dataclasses.replace(config, seed=seed))
    return Capture.load(folder)


def evaluate(init: str, scene: str, ideal: bool = False, seed: int = 0) -> dict:
    """Run one init on one scene and score it: the figures of docs/benchmarks.md."""
    capture = load_scene(scene, ideal, seed)
    start = time.perf_counter()
    result = entries("init")[init]().run(capture)
    elapsed = time.perf_counter() - start
    quality = init_quality(capture, result, time_s=elapsed).to_dict()
    return {"init": init, "scene": scene, **quality, "metric_scale": result.stats.get("metric_scale")}


@pytest.mark.parametrize("scene", SCENE_NAMES)
@pytest.mark.parametrize("init", INIT_NAMES)
def test_init(benchmark, init: str, scene: str) -> None:
    capture = load_scene(scene)
    config = entries("init")[init]()
    result = benchmark.pedantic(config.run, args=(capture,), rounds=1, iterations=1)
    benchmark.extra_info.update(init_quality(capture, result).to_dict())


def markdown_table(rows: list[dict]) -> str:
    cols = ["init", "scene", "points", "time_s", "accuracy_median_m", "completeness_5cm", "accuracy_gauge_median_m", "accuracy_gauge_p90_m", "completeness_gauge_2cm", "completeness_gauge_5cm", "gauge_scale", "metric_scale"]
    fmt = lambda v: "-" if v is None else f"{v:.4g}" if isinstance(v, float) else str(v)  # noqa: E731
    lines = ["| " + " | ".join(cols) + " |", "|" + "---|" * len(cols)]
    lines += ["| " + " | ".join(fmt(r.get(c)) for c in cols) + " |" for r in rows]
    return "\n".join(lines)


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description="Quality figures of the initializations on the five synthetic rooms.")
    parser.add_argument("inits", nargs="*", metavar="INIT", help=f"default: all of {', '.join(INIT_NAMES)}")
    parser.add_argument("--ideal", action="store_true", help="exact priors, no drift")
    parser.add_argument("--seed", type=int, default=0, help="the generator's seed (default 0)")
    args = parser.parse_args()
    unknown = sorted(set(args.inits) - set(INIT_NAMES))
    if unknown:
        parser.error(f"unknown init {', '.join(unknown)}: choose from {', '.join(INIT_NAMES)}")
    print(markdown_table([evaluate(i, s, args.ideal, args.seed) for i in args.inits or INIT_NAMES for s in SCENE_NAMES]))
