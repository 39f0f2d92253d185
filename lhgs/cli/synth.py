"""`lhgs synth`: write synthetic captures of the built-in rooms."""

from __future__ import annotations

import argparse
import dataclasses
import re

HELP = "Write synthetic lighthouse-sweep captures of the built-in rooms"


def configure(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("names", nargs="+", metavar="NAME",
                        help="scene names (playroom, bedroom, primary_bedroom, living_room, studio) or 'all'")
    parser.add_argument("--out", required=True, help="output folder; each scene is written to OUT/NAME/")
    parser.add_argument("--res", default=None, metavar="WxH", help="image size in pixels (default 160x120)")
    parser.add_argument("--frames", type=int, default=None, help="frames in the sweep (default 48)")
    parser.add_argument("--seed", type=int, default=None, help="random seed of the camera and its effects (default 0)")
    parser.add_argument("--config", default=None, metavar="TOML",
                        help="a SynthConfig table; the flags above override it")
    parser.add_argument("--ideal", action="store_true",
                        help="switch every camera effect off (exact priors, no drift, unit exposure)")
    parser.add_argument("--priors", default=None, metavar="LEVEL",
                        help="prior-quality level: ideal, good, typical (default) or poor")
    parser.add_argument("--prior-depth-space", default=None, choices=("depth", "inverse"),
                        help="write depth priors affine in z (depth, default) "
                             "or in 1/z (inverse, as relative-depth networks)")


def run(args: argparse.Namespace) -> int:
    from lhgs.config import load_toml
    from lhgs.errors import ConfigError
    from lhgs.synth import SCENES, SynthConfig, generate
    from lhgs.synth.phone.prior_levels import PRIOR_LEVELS, with_prior_level

    names = list(SCENES) if args.names == ["all"] else args.names
    for name in names:
        if name not in SCENES:
            raise ConfigError("lhgs synth", "NAME", f"unknown scene {name!r} (known: {', '.join(SCENES)}, or 'all')")
    if args.config and args.ideal:
        raise ConfigError("lhgs synth", "--ideal", "cannot be combined with --config")
    cfg = load_toml(SynthConfig, args.config) if args.config else SynthConfig.ideal() if args.ideal else SynthConfig()
    overrides = {"frames": args.frames, "seed": args.seed}
    if args.res is not None:
        overrides["width"], overrides["height"] = parse_size("lhgs synth", args.res)
    cfg = dataclasses.replace(cfg, **{k: v for k, v in overrides.items() if v is not None})
    if args.priors is not None:
        if args.priors not in PRIOR_LEVELS:
            raise ConfigError("lhgs synth", "--priors",
                              f"unknown level {args.priors!r} (known: {', '.join(PRIOR_LEVELS)})")
        cfg = with_prior_level(cfg, args.priors)
    if args.prior_depth_space is not None:
        cfg = dataclasses.replace(cfg, depth_prior=dataclasses.replace(cfg.depth_prior, space=args.prior_depth_space))
    for name in names:
        print(f"wrote {generate(name, args.out, cfg)}")
    return 0


def parse_size(command: str, text: str) -> tuple[int, int]:
    """(W, H) of a ``--res WxH`` argument; a ConfigError naming the flag otherwise."""
    from lhgs.errors import ConfigError

    match = re.fullmatch(r"(\d+)x(\d+)", text)
    if match is None or min(int(match[1]), int(match[2])) < 1:
        raise ConfigError(command, "--res", f"{text!r} is not of the form WxH (e.g. 160x120)")
    return int(match[1]), int(match[2])
