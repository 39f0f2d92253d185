"""Initializations on the five synthetic rooms (the default `typical` priors, 48 frames at 160x120): time per
init, with accuracy and completeness in ``extra_info``.

    pytest benchmarks/bench_init.py --benchmark-only [-k plane_scaffold]
    python benchmarks/bench_init.py [--ideal] [--priors LEVEL] [--prior-depth-space SPACE] [--seed N] [INIT ...]
    # a Markdown table of the quality figures

``--ideal`` uses ``SynthConfig.ideal()`` (exact priors, no drift) in scenes of their own;
``--priors LEVEL`` a prior-quality level (``lhgs.synth.phone.prior_levels``; default ``typical``) and
``--prior-depth-space inverse`` inverse-depth priors, each in scenes of their own; ``--seed N``
the generator's seed N (other sweep jitter, drift and prior errors; 0 is the default);
``--prior-units F`` every prior's scale and shift times F (a relative prior's units).

Every registered init entry is benchmarked, so entries added later join without edits.
Scenes are generated once into ``$LHGS_BENCH_SCENES`` (default: a temporary folder).
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

import pytest

from lhgs.data.capture import Capture
from lhgs.init.quality import init_quality
from lhgs.registry import entries
from lhgs.synth import SCENES, SynthConfig, generate
from lhgs.synth.phone.prior_levels import DEFAULT_LEVEL, PRIOR_LEVELS, with_prior_level

SCENE_NAMES = tuple(SCENES)
INIT_NAMES = tuple(sorted(entries("init")))


@dataclass(frozen=True)
class Setting:
    """How the benchmark's scenes are generated; each setting has a folder of its own."""

    ideal: bool = False  # SynthConfig.ideal(): exact priors, no drift, unit exposure
    priors: str = DEFAULT_LEVEL  # prior-quality level (ignored with ideal)
    space: str = "depth"  # prior_depth_space
    seed: int = 0
    # Every prior's scale and shift times this: a relative prior's units are arbitrary (the
    # generator's per-frame scales have a median of 1), and the scaffold must not lean on them.
    units: float = 1.0

    def folder(self) -> Path:
        root = os.environ.get("LHGS_BENCH_SCENES")
        base = Path(root) if root else Path(tempfile.gettempdir()) / "lhgs_bench_scenes"
        name = "ideal" if self.ideal else self.priors
        units = "" if self.units == 1.0 else f"-units{self.units:g}"
        return base / f"{name}-{self.space}-seed{self.seed}{units}"

    def config(self) -> SynthConfig:
        cfg = SynthConfig.ideal() if self.ideal else with_prior_level(SynthConfig(), self.priors)
        prior = cfg.depth_prior
        scaled = lambda r: tuple(self.units * v for v in r)  # noqa: E731
        prior = dataclasses.replace(prior, space=self.space, scale_range=scaled(prior.scale_range),
                                    shift_range=scaled(prior.shift_range),
                                    inverse_shift_range=scaled(prior.inverse_shift_range))
        return dataclasses.replace(cfg, seed=self.seed, depth_prior=prior)


def load_scene(name: str, setting: Setting = Setting()) -> Capture:
    folder = setting.folder() / name
    if not (folder / "transforms.json").is_file():
        generate(name, setting.folder(), setting.config())
    return Capture.load(folder)


def evaluate(init: str, scene: str, setting: Setting = Setting()) -> dict:
    """Run one init on one scene and score it: the figures of docs/benchmarks.md."""
    capture = load_scene(scene, setting)
    start = time.perf_counter()
    result = entries("init")[init]().run(capture)
    elapsed = time.perf_counter() - start
    quality = init_quality(capture, result, time_s=elapsed).to_dict()
    priors = "ideal" if setting.ideal else setting.priors
    return {"init": init, "scene": scene, "priors": priors, "space": setting.space, "units": setting.units,
            **quality, "metric_scale": result.stats.get("metric_scale"),
            "metric_scale_interval": result.stats.get("metric_scale_interval")}


@pytest.mark.parametrize("scene", SCENE_NAMES)
@pytest.mark.parametrize("init", INIT_NAMES)
def test_init(benchmark, init: str, scene: str) -> None:
    capture = load_scene(scene)
    config = entries("init")[init]()
    result = benchmark.pedantic(config.run, args=(capture,), rounds=1, iterations=1)
    benchmark.extra_info.update(init_quality(capture, result).to_dict())


def markdown_table(rows: list[dict]) -> str:
    cols = ["init", "scene", "priors", "space", "points", "time_s", "accuracy_median_m", "completeness_5cm",
            "accuracy_gauge_median_m", "accuracy_gauge_p90_m", "completeness_gauge_2cm", "completeness_gauge_5cm",
            "gauge_scale", "metric_scale", "metric_scale_interval"]

    def fmt(v) -> str:
        if isinstance(v, (tuple, list)):
            return "-".join(fmt(x) for x in v)
        return "-" if v is None else f"{v:.4g}" if isinstance(v, float) else str(v)

    lines = ["| " + " | ".join(cols) + " |", "|" + "---|" * len(cols)]
    lines += ["| " + " | ".join(fmt(r.get(c)) for c in cols) + " |" for r in rows]
    return "\n".join(lines)


if __name__ == "__main__":
    from lhgs import numerics_mkl

    numerics_mkl.restart_with_intel_path()  # as the CLI does: MKL's one code path on every CPU
    parser = argparse.ArgumentParser(description="Quality figures of the initializations on the five synthetic rooms.")
    parser.add_argument("inits", nargs="*", metavar="INIT", help=f"default: all of {', '.join(INIT_NAMES)}")
    parser.add_argument("--ideal", action="store_true", help="exact priors, no drift")
    parser.add_argument("--priors", default=DEFAULT_LEVEL, choices=tuple(PRIOR_LEVELS), help="prior-quality level")
    parser.add_argument("--prior-depth-space", default="depth", choices=("depth", "inverse"))
    parser.add_argument("--seed", type=int, default=0, help="the generator's seed (default 0)")
    parser.add_argument("--prior-units", type=float, default=1.0,
                        help="every prior's scale and shift times this (a relative prior's arbitrary units)")
    args = parser.parse_args()
    setting = Setting(args.ideal, args.priors, args.prior_depth_space, args.seed, args.prior_units)
    unknown = sorted(set(args.inits) - set(INIT_NAMES))
    if unknown:
        parser.error(f"unknown init {', '.join(unknown)}: choose from {', '.join(INIT_NAMES)}")
    print(markdown_table([evaluate(i, s, setting) for i in args.inits or INIT_NAMES for s in SCENE_NAMES]))
