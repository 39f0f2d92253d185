"""The kernels' compilation before a run's clock (``lhgs.render.warmup``): it compiles exactly the
specialisations a run then calls, and leaves the run's numbers alone."""

from __future__ import annotations

import json
import subprocess
import sys
import textwrap

import torch

from lhgs.registry import build_config as build
from lhgs.render.warmup import compile_kernels

# In a fresh interpreter: warm, then a LighthouseGS-like render (SH degree 3, depth, normals,
# absolute gradients, a pose gradient) of a real model, forward and backward; print each numba
# kernel's number of compiled signatures after the warm-up and after the render.
_PROBE = textwrap.dedent("""
    import json
    from lhgs import numerics  # before torch, as every entry point
    import torch
    numerics.apply_runtime()
    from lhgs.registry import build_config as build
    from lhgs.render.colour import normals_fused, sh_fused
    from lhgs.render.cpu import extension
    from lhgs.render.warmup import compile_kernels
    kernels = {"sh_forward": sh_fused._forward, "sh_backward": sh_fused._backward,
               "normals_forward": normals_fused._forward, "normals_backward": normals_fused._backward}
    backend = build("backend", {"name": "cpu"})
    compile_kernels(backend)
    warmed = {k: len(d.signatures) for k, d in kernels.items()}
    loaded = extension.is_loaded()
    from lhgs.context.render import Needs, render_views
    from lhgs.init.gaussians import GaussianParams
    from lhgs.model.gaussians import GaussianModel, OptimConfig
    g = torch.Generator().manual_seed(0)
    n = 300
    params = GaussianParams(means=torch.rand(n, 3, generator=g) + torch.tensor([-0.5, -0.5, 1.5]),
                            quats=torch.randn(n, 4, generator=g), scales=torch.full((n, 3), 0.03),
                            opacities=torch.full((n,), 0.6), sh0=torch.rand(n, 1, 3, generator=g),
                            shN=torch.zeros(n, 15, 3))
    model = GaussianModel.from_params(params, OptimConfig(), 1.0)
    viewmats = torch.eye(4)[None].requires_grad_()
    Ks = torch.tensor([[[60.0, 0.0, 32.0], [0.0, 60.0, 24.0], [0.0, 0.0, 1.0]]])
    r = render_views(model, viewmats, Ks, 64, 48, backend, 3, Needs(depth=True, normals=True), absgrad=True)
    (r.image.sum() + r.depth.sum() + r.normals.sum()).backward()
    after = {k: len(d.signatures) for k, d in kernels.items()}
    print(json.dumps({"warmed": warmed, "after": after, "loaded": loaded}))
""")


def test_the_warm_up_compiles_every_kernel_a_run_calls_and_no_other():
    out = subprocess.run([sys.executable, "-c", _PROBE], capture_output=True, text=True, check=True).stdout
    found = json.loads(out.strip().splitlines()[-1])
    assert found["loaded"], "the C++ extension was not loaded by the warm-up"
    assert all(n == 1 for n in found["warmed"].values()), found["warmed"]
    assert found["after"] == found["warmed"], "the run compiled a specialisation the warm-up did not"


def test_the_warm_up_draws_no_random_numbers():
    before = torch.random.get_rng_state()
    compile_kernels(build("backend", {"name": "cpu"}))
    assert torch.equal(torch.random.get_rng_state(), before)


def test_backends_without_cpu_kernels_take_no_time():
    assert compile_kernels(build("backend", {"name": "torch"})) == 0.0
