"""``sosmc-gym atlas``: 2-D robustness map (RMS, log colour, and stability boundary) over two context features."""

from __future__ import annotations

import argparse

from ..argtypes import checked, float_range, int_range, nonempty_path
from ..errors import SosmcError
from ._options import context_file

EXAMPLES = """\
examples:
  sosmc-gym atlas --out atlas                       # alpha x tau_e (both motors) of SOSMC gamma=0, 100, modified
  sosmc-gym atlas --x tau_e --y tau_m --policy sosmc:gamma=100 --out te_tm
  sosmc-gym atlas --x payload --x-range 0 20 --x-scale linear --y path.period --y-range 1 4 --out pay_per
  sosmc-gym atlas --x friction.F_v --x-range 0 40 --x-scale linear --y delay --y-range 0 2 --out fric_delay

features: any dotted feature of Context.replace (docs/contexts.md), the derived alpha, motor_r.tau_e, ...;
motor.X / friction.X / disturbance.X / sensor.X set both joints; tau_e and tau_m are both motors (as Figs. 3, 4).
"""

#: The default map: the paper's alpha x tau_e plane.
DEFAULTS = {"x": ("alpha", 0.2, 2.0, "log"), "y": ("tau_e", 1e-3, 1e-2, "log")}

#: The default policies: the three laws of the paper's claims.
DEFAULT_POLICIES = ("sosmc:gamma=0", "sosmc:gamma=100", "sosmc_modified:gamma=100")


def _policy(text: str) -> str:
    from ..bench.atlas.spec import PolicySpec

    PolicySpec.parse(text)
    return text


def _feature(text: str) -> str:
    from ..bench.atlas import default_base
    from ..bench.atlas.spec import resolve_feature

    resolve_feature(text, default_base())  # the name's validity (a --context base is checked again at run time)
    return text


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.epilog = EXAMPLES
    number = float_range(-1e12, 1e12)
    for a in ("x", "y"):
        name, lo, hi, scale = DEFAULTS[a]
        g = p.add_argument_group(f"{a} axis")
        g.add_argument(f"--{a}", type=checked(_feature, "feature"), default=name, metavar="FEATURE",
                       help=f"context feature of the {a} axis")  # fmt: skip
        g.add_argument(f"--{a}-range", type=number, nargs=2, default=None, metavar=("LO", "HI"),
                       help=f"range of the {a} axis in the feature's unit (default: {lo:g} {hi:g} for the default "
                            f"feature; required for any other)")  # fmt: skip
        g.add_argument(f"--n{a}", type=int_range(2, 512), default=64, help=f"grid points along {a}")
        g.add_argument(f"--{a}-scale", choices=["linear", "log"], default=None,
                       help=f"spacing of the {a} grid (default: {scale} for the default feature, else linear)")
    p.add_argument("--policy", "-p", action="append", type=checked(_policy, "policy"), default=None, metavar="P",
                   help="reference controller NAME or NAME:gamma=G (repeatable: panels side by side; default: "
                        + ", ".join(DEFAULT_POLICIES) + ")")  # fmt: skip
    p.add_argument("--context", type=context_file, default=None, metavar="FILE.json",
                   help="base context of every point (a Context.to_json file; default: the benchmark with the "
                        "actuator limit off, the paper's model)")  # fmt: skip
    p.add_argument("--bisect", type=int_range(0, 30), default=8,
                   help="bisection steps per stability edge (the edge to 2^-N of a grid cell)")
    p.add_argument("--threads", type=int_range(1, 64), default=1,
                   help="numba threads of the batched env (same results; 1 is fastest on a busy machine)")
    p.add_argument("--out", "-o", type=nonempty_path, default="atlas", metavar="DIR",
                   help="output directory (atlas.csv, boundary.csv, atlas.json, atlas.png); must be new or empty")
    p.add_argument("--force", action="store_true", help="overwrite the atlas files of a non-empty DIR")
    p.add_argument("--no-figure", action="store_true", help="skip atlas.png (no matplotlib needed)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")


def axis_from_args(args: argparse.Namespace, a: str) -> object:
    """The :class:`~sosmc_gym.bench.atlas.Axis` of ``--{a}``, ``--{a}-range``, ``--n{a}``, ``--{a}-scale``."""
    from ..bench.atlas import Axis

    feature = getattr(args, a)
    rng = getattr(args, f"{a}_range")
    scale = getattr(args, f"{a}_scale")
    name, lo, hi, default_scale = DEFAULTS[a]
    if rng is None:
        if feature != name:
            raise SosmcError(f"--{a} {feature}: give its range with --{a}-range LO HI")
        rng = (lo, hi)
    if scale is None:
        scale = default_scale if feature == name else "linear"
    return Axis(feature, rng[0], rng[1], getattr(args, f"n{a}"), scale)


def run(args: argparse.Namespace) -> int:
    """Compute the atlas, write its files, print one line per policy; returns 0."""
    from ..bench.atlas import run_atlas
    from ..files import check_dir_path, holds_anything, is_incomplete

    x, y = axis_from_args(args, "x"), axis_from_args(args, "y")
    out = check_dir_path(args.out)
    # fail before the run, not after it (a partial set of a run that died is replaced, as claim_dir does)
    if holds_anything(out) and not is_incomplete(out) and not args.force:
        raise SosmcError(f"the output directory {str(out)!r} is not empty; choose another one or pass --force")
    if not args.no_figure:  # a missing matplotlib is reported before the run, not after it
        from ..bench.atlas.plot import figure_class

        figure_class()
    policies = args.policy or list(DEFAULT_POLICIES)
    atlas = run_atlas(x, y, policies, base=args.context, n_bisect=args.bisect, num_threads=args.threads,
                      progress=not args.no_progress)  # fmt: skip
    paths = atlas.write(out, force=args.force, figure=not args.no_figure)
    for m in atlas.maps:
        s = m.summary()
        rng = f"rms {s['rms_min']:.3g} .. {s['rms_max']:.3g} m" if "rms_min" in s else "no stable point"
        print(f"{s['label']}: stable on {100 * s['stable_fraction']:.1f} % of the map, {rng}, "
              f"{s['edges']} boundary edges, {s['seconds']:.1f} s")  # fmt: skip
    print(f"{len(atlas.xs)} x {len(atlas.ys)} points x {len(atlas.maps)} policies in {atlas.wall_time:.1f} s; "
          f"wrote {', '.join(str(p) for p in paths)}")  # fmt: skip
    return 0
