"""The fused loss terms' compilation before a run's clock (``lhgs.regularizer.compiled``): it
compiles exactly the specialisations a LighthouseGS step then calls, and only when a term is fused."""

from __future__ import annotations

import json
import subprocess
import sys
import textwrap

from lhgs.regularizer.compiled import compile_fused_terms
from lhgs.regularizer.photometric import Photometric

# In a fresh interpreter: compile, then every fused term on maps of a real step's types (forward
# and backward); print each kernel's number of compiled signatures after each.
_PROBE = textwrap.dedent("""
    import json
    from lhgs import numerics  # before torch, as every entry point
    import torch
    numerics.apply_runtime()
    from lhgs.context.cameras import Cameras
    from lhgs.context.render import Render
    from lhgs.context.step import Priors, StepContext
    from lhgs.regularizer import photometric_fused, pixel_terms_fused
    from lhgs.regularizer.compiled import compile_fused_terms
    from lhgs.regularizer.depth_normal import DepthNormal
    from lhgs.regularizer.normal_cos import NormalCos
    from lhgs.regularizer.normal_smooth import NormalSmooth
    from lhgs.regularizer.photometric import Photometric
    kernels = {name: getattr(module, name) for module in (photometric_fused, pixel_terms_fused)
               for name in dir(module) if name.endswith(("_forward", "_backward"))}
    terms = [Photometric(fused=True), NormalCos(fused=True), NormalSmooth(fused=True), DepthNormal(fused=True),
             DepthNormal(normal_source="rendered", fused=True)]
    compile_fused_terms(terms[:1])
    warmed = {k: len(d.signatures) for k, d in kernels.items()}
    g = torch.Generator().manual_seed(0)
    C, H, W = 1, 48, 64
    image = torch.rand(C, H, W, 3, generator=g).requires_grad_()
    normals = torch.nn.functional.normalize(torch.randn(C, H, W, 3, generator=g), dim=-1).requires_grad_()
    depth = (1.0 + torch.rand(C, H, W, 1, generator=g)).requires_grad_()
    alphas = torch.rand(C, H, W, 1, generator=g)
    Ks = torch.tensor([[[60.0, 0.0, 32.0], [0.0, 60.0, 24.0], [0.0, 0.0, 1.0]]])
    render = Render(image=image, raw_image=image, alphas=alphas, depth=depth, normals=normals, meta={})
    ctx = StepContext(step=0, clock=None, model=None, frame_ids=torch.arange(C),
                      cameras=Cameras(torch.eye(4)[None], Ks, W, H), train_cameras=None,
                      target=torch.rand(C, H, W, 3, generator=g), render=render,
                      priors=Priors(normal=normals.detach().flip(-1)))
    sum(term.loss(ctx) for term in terms).backward()
    after = {k: len(d.signatures) for k, d in kernels.items()}
    print(json.dumps({"warmed": warmed, "after": after}))
""")


def test_compiles_every_pass_a_step_calls_and_no_other():
    out = subprocess.run([sys.executable, "-c", _PROBE], capture_output=True, text=True, check=True).stdout
    found = json.loads(out.strip().splitlines()[-1])
    assert len(found["warmed"]) == 8 and all(n == 1 for n in found["warmed"].values()), found["warmed"]
    assert found["after"] == found["warmed"], "a step compiled a specialisation the warm-up did not"


def test_nothing_to_compile_without_a_fused_term():
    assert compile_fused_terms([Photometric()]) == 0.0
