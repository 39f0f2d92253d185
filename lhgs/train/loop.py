"""The training loop: one function that calls the registered modules through their hooks.

Per step: pick a training view, correct its pose (pose slot), render (backend slot), correct its
tone (tone slot), sum the weighted loss terms (regularizer slot), backward, step every
optimiser, then let the strategy grow and prune (strategy slot). The loop never branches on a
module's type. Wall-clock training time excludes the periodic test evaluation, so curve.csv
gives error against training time.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from functools import reduce

import torch

from lhgs.context.cameras import Cameras
from lhgs.context.clock import Clock
from lhgs.context.render import Needs, Render, RenderCall
from lhgs.context.setup import SetupContext
from lhgs.context.step import Priors, StepContext
from lhgs.data import scene_scale
from lhgs.data.capture import Capture
from lhgs.data.views import ViewSet, load_scene
from lhgs.eval.trained import Trained
from lhgs.init.cache import load_or_run
from lhgs.init.gaussians import init_gaussians
from lhgs.model.base import Model
from lhgs.regularizer.compiled import compile_fused_terms
from lhgs.regularizer.photometric import Photometric
from lhgs.render.validation import RenderInputError
from lhgs.render.warmup import compile_kernels
from lhgs.train.config import Modules, TrainConfig, build_modules
from lhgs.train.guard import check_finite, check_loss
from lhgs.train.progress import Progress
from lhgs.train.stopwatch import Stopwatch

# Called at curve points with (step, train_s, trained-so-far); its time is not training time.
CurveHook = Callable[[int, float, Trained], None]


def needs_of(modules: Modules) -> Needs:
    return reduce(lambda a, b: a | b, (term.needs() for term in modules.regularizers.values()), Needs())


def train(capture: Capture, cfg: TrainConfig, on_curve: CurveHook | None = None,
          progress: Progress | None = None) -> Trained:
    modules = build_modules(cfg)
    needs = needs_of(modules)
    torch.manual_seed(cfg.seed)
    generator = torch.Generator().manual_seed(cfg.seed)
    scene = load_scene(capture, cfg.data.max_width, needs)
    train_views = scene.train
    init_start = time.perf_counter()
    init, hit = load_or_run(capture, modules.init)
    init_s = time.perf_counter() - init_start
    scale = cfg.scene_scale or scene_scale.of_rule(cfg.scene_scale_rule, train_views.cameras.viewmats,
                                                   init.points.means)
    start = init_gaussians(init.points, cfg.gaussians)
    model = modules.model.build(start, cfg.optim, scale)
    if init.viewmats is not None:  # an init that estimates its own poses replaces the device poses,
        # of the test views too: they must live in the frame the Gaussians are built in
        for views in (train_views, scene.test):
            views.cameras.viewmats = torch.as_tensor(init.viewmats[views.frame_ids],
                                                     dtype=torch.float32).reshape(-1, 4, 4)
    n_train = len(train_views.frame_ids)
    setup = SetupContext(scene_scale=scale, synthetic=scene.synthetic, planar=start.planar, n_train_views=n_train,
                         n_gaussians=len(model))
    pose, tone = modules.pose.build(setup.n_train_views), modules.tone.build(setup.n_train_views)
    aux_optims = [o for o in (modules.pose.optimizer(pose, cfg.steps), modules.tone.optimizer(tone, cfg.steps)) if o]
    strategy = modules.strategy
    state = strategy.initialize_state(setup)
    # The model parameters some term gives a gradient on Gaussians out of view (visible-only Adam).
    out_of_view = frozenset(name for term in modules.regularizers.values() if term.weight
                            for name in getattr(term, "rows_out_of_view", ()))
    clock = Clock(cfg.steps)
    watch = Stopwatch()
    trained = Trained(model, pose, tone, scene, modules.backend, _photometric(modules), scene_scale_m=scale,
                      init_s=init_s, init_cache_hit=hit, stage_s=watch.seconds, strategy_state=state)
    cams = train_views.cameras
    order = torch.empty(0, dtype=torch.long)
    # A one-time cost of the machine, not of the run.
    trained.compile_s = compile_kernels(modules.backend) + compile_fused_terms(modules.regularizers.values())
    train_s, tick = 0.0, time.perf_counter()
    for step in range(cfg.steps):
        watch.restart()
        if len(model) == 0:
            break  # every Gaussian was pruned: a defined outcome, reported by the caller
        if len(order) == 0:  # a new epoch: every training view once, in random order (3DGS)
            order = torch.randperm(n_train, generator=generator)
        ids, order = order[:1], order[1:]
        model.schedule(clock.progress(step))
        viewmats = pose(cams.viewmats[ids], ids)
        call = RenderCall(model, viewmats, cams.Ks[ids], cams.width, cams.height, modules.backend,
                          model.active_sh_degree(clock.paper(step)))
        with _step_named(step, model, viewmats):
            render = call(needs, strategy.absgrad)
        render.image = tone(render.raw_image, ids)
        watch.lap("render")
        ctx = StepContext(step=step, clock=clock, model=model, frame_ids=ids,
                          cameras=Cameras(viewmats, call.Ks, cams.width, cams.height), train_cameras=cams,
                          target=train_views.images[ids], render=render, priors=_priors(train_views, ids),
                          state=state, generator=generator, rerender=call)
        strategy.step_pre_backward(ctx)
        ctx.losses = {name: term.weight * term.loss(ctx) for name, term in modules.regularizers.items() if term.weight}
        loss = sum(ctx.losses.values())
        check_loss(step, loss, ctx.losses)
        watch.lap("loss")
        loss.backward()
        watch.lap("backward")
        model.step(_seen(render), out_of_view)
        for opt in aux_optims:
            opt.step()
        watch.lap("optimizer")
        strategy.step_post_backward(ctx)
        cfg.limits.check(step, len(model))
        model.zero_grad()
        for opt in aux_optims:
            opt.zero_grad()
        watch.lap("strategy")
        if (step + 1) % cfg.log_every == 0 or step + 1 == cfg.steps:
            check_finite(step, model.guarded())
        now = time.perf_counter()
        train_s += now - tick
        trained.train_s, trained.steps_done = train_s, step + 1
        if progress is not None:
            progress.update(step, loss, render.image[0], ctx.target[0], len(model), train_s)
        if on_curve is not None and (clock.every(step + 1, cfg.eval.curve_every) or step + 1 == cfg.steps):
            with torch.no_grad(), _step_named(step, model):
                on_curve(step + 1, train_s, trained)
        tick = time.perf_counter()
    trained.summary = strategy.summary(state)
    return trained


@contextmanager
def _step_named(step: int, model: Model, viewmats: torch.Tensor | None = None) -> Iterator[None]:
    """The renderer refuses non-finite inputs before any loss exists: name the step and tensor too."""
    try:
        yield
    except RenderInputError:
        check_finite(step, {**({"viewmats": viewmats} if viewmats is not None else {}), **model.guarded()})
        raise


def _photometric(modules: Modules) -> Photometric:
    """The run's photometric term, or the default one where a method trains without it."""
    return modules.regularizers.get("photometric", Photometric())


def _seen(render: Render) -> torch.Tensor | None:
    """[N] bool: the Gaussians some view of the step saw; None for a model rendered in groups."""
    visible = render.meta.get("visible")
    return None if visible is None else visible.any(dim=0)


def _priors(views: ViewSet, ids: torch.Tensor) -> Priors:
    """The priors of training views ``ids`` [C] that some module asked for."""
    return Priors(
        depth=None if views.prior_depths is None else views.prior_depths[ids],
        normal=None if views.prior_normals is None else views.prior_normals[ids],
    )
