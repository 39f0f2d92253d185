"""Tiny synthetic captures for training tests, written once per session by the real generator."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import pytest
import torch

from lhgs.synth import SynthConfig, generate
from lhgs.synth.phone.prior_levels import with_prior_level


def smoke_capture(root: Path, scene: str = "playroom", frames: int = 16, width: int = 64, height: int = 48,
                  ideal: bool = False) -> Path:
    # "good" priors: 16 frames at 64x48 overlap too little for the scaffold to hold together on
    # the default "typical" priors (30 cm off), and these tests are about training, not the init.
    cfg = SynthConfig.ideal() if ideal else with_prior_level(SynthConfig(), "good")
    cfg = dataclasses.replace(cfg, width=width, height=height, frames=frames, spp=1)
    return generate(scene, root, cfg)


@pytest.fixture(scope="module", autouse=True)
def one_thread():
    # With the other core busy (long jobs beside the tests), two OpenMP threads wait on each
    # other in every parallel region: one thread ran these renders 6-20x faster. Results match
    # across thread counts (checked on a run's metrics).
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(threads)


@pytest.fixture(scope="module", autouse=True)
def cache_env(tmp_path_factory):
    # One init cache for the module's runs, outside the repository.
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv("LHGS_CACHE_DIR", str(tmp_path_factory.mktemp("cache")))
        yield
