"""``sosmc-gym evaluate``: reference controllers on the nominal benchmark."""

from __future__ import annotations

import argparse
import json
import re
from pathlib import Path
from typing import Any

from rich.console import Console
from rich.table import Table

from ..argtypes import ALPHA, GAMMA, REVOLUTIONS, TAU_E, TAU_M, nonempty_path, nonempty_str
from ..controllers import CONTROLLERS, make_controller
from ..envs.evaluation import evaluate
from ..errors import SosmcError
from ..sim.params import PlantParams

#: What ``sosmc-gym evaluate`` runs by default: (label, controller name, keyword arguments).
DEFAULT_SET = (
    ("SOSMC gamma=0", "sosmc", {"gamma": 0.0}),
    ("SOSMC gamma=100", "sosmc", {"gamma": 100.0}),
    ("modified SOSMC gamma=100", "sosmc_modified", {"gamma": 100.0}),
    ("Kelly gamma=100", "kelly", {"gamma": 100.0}),
    ("computed-torque PD", "pd", {}),
)

#: Controllers without adaptation: ``--gamma`` does not apply to them.
NON_ADAPTIVE = ("pd",)


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--controller", "-c", action="append", default=None, metavar="NAME",
                   help=f"controller to run (repeatable); one of {sorted(CONTROLLERS)}; default: the paper's set")
    p.add_argument("--gamma", type=GAMMA, default=None,
                   help="adaptation gain scale, Gamma = gamma diag(10, 1, 1), of every adaptive controller run "
                        "(with the default set: its adaptive controllers at this gamma instead of theirs; "
                        "default: each controller's own)")  # fmt: skip
    p.add_argument("--alpha", type=ALPHA, default=1.0,
                   help="initial-estimate scale theta_hat(0) = alpha * nominal")
    p.add_argument("--tau-e", type=TAU_E, default=None,
                   help="motor electrical time constant [s] (varies L; default: Table 2, 2.5 ms)")
    p.add_argument("--tau-m", type=TAU_M, default=None,
                   help="motor mechanical time constant [s] (varies k_m; default: Table 2, 8.8 ms)")
    p.add_argument("--rigid", action="store_true", help="simulate without motor dynamics (f = u)")
    p.add_argument("--trajectory", type=nonempty_str, default="circle", help="desired path name")
    p.add_argument("--revolutions", type=REVOLUTIONS, default=2.0,
                   help="episode length in revolutions")
    p.add_argument("--json", action="store_true", help="print JSON instead of a table")
    p.add_argument("--save", type=nonempty_path, default=None, metavar="FILE",
                   help="write each episode's full time series (t, q, q_dot, q_d and derivatives, u, f, theta_hat, "
                        "s, s_dot, the context, provenance) to FILE; the suffix picks the format: .mat, .npz, .csv "
                        ".parquet; with several controllers FILE-<policy>.<suffix> each (default: no file)")
    p.add_argument("--force", action="store_true", help="with --save: replace existing files (atomically)")


def jobs_from_args(args: argparse.Namespace) -> list[tuple[str, str, dict[str, Any]]]:
    """The ``(label, controller name, keyword arguments)`` the options select.

    ``--gamma`` applies to every adaptive controller selected; the labels carry the gamma each
    row ran with. ``--gamma`` with non-adaptive controllers only is an error (it would be ignored).
    """
    if args.controller:
        for name in args.controller:
            if name not in CONTROLLERS:
                raise SosmcError(f"Unknown controller {name!r}. Available: {sorted(CONTROLLERS)}")
        names = list(dict.fromkeys(args.controller))  # once each, in order
        if args.gamma is not None and all(n in NON_ADAPTIVE for n in names):
            raise SosmcError(f"--gamma does not apply to {names} (no adaptation)")
        jobs = []
        for name in names:
            if args.gamma is None or name in NON_ADAPTIVE:
                jobs.append((name, name, {}))
            else:
                jobs.append((f"{name} gamma={args.gamma:g}", name, {"gamma": args.gamma}))
        return jobs
    if args.gamma is None:
        return [(label, name, dict(kw)) for label, name, kw in DEFAULT_SET]
    jobs = []
    for label, name, kw in DEFAULT_SET:
        if "gamma" in kw:
            label, kw = f"{label.rsplit(' gamma=', 1)[0]} gamma={args.gamma:g}", {**kw, "gamma": args.gamma}
        if label not in [j[0] for j in jobs]:  # SOSMC gamma=0 and gamma=100 become one row
            jobs.append((label, name, dict(kw)))
    return jobs


def save_paths(save: Path, labels: list[str], force: bool = False) -> list[Path]:
    """The export file of each job: ``save`` itself for one job, ``STEM-<label>SUFFIX`` for several.

    Checked before anything runs (:func:`~sosmc_gym.bench.export.check_export_path`): a known suffix,
    files that do not exist yet (unless ``force``), one file per job.
    """
    from ..bench.export import check_export_path

    check_export_path(save, force=force)
    if len(labels) == 1:
        return [Path(save)]
    paths = []
    for label in labels:
        slug = re.sub(r"[^A-Za-z0-9.=+-]+", "_", label).strip("_")
        paths.append(check_export_path(Path(save).with_name(f"{Path(save).stem}-{slug}{Path(save).suffix}"), force))
    if len(set(paths)) != len(paths):
        raise SosmcError(f"--save: two policies would write the same file: {[str(p) for p in paths]}")
    return paths


def run(args: argparse.Namespace) -> int:
    plant = PlantParams(rigid=args.rigid)
    if args.tau_e is not None:
        plant = plant.with_tau_e(args.tau_e)
    if args.tau_m is not None:
        plant = plant.with_tau_m(args.tau_m)
    jobs = jobs_from_args(args)
    saves = save_paths(args.save, [label for label, _, _ in jobs], args.force) if args.save is not None else None
    if args.force and args.save is None:
        raise SosmcError("--force applies to --save only (nothing else is written)")
    rows = []
    for i, (label, name, kw) in enumerate(jobs):
        ctrl = make_controller(name, alpha=args.alpha, **kw)
        if saves is None:
            res = evaluate(ctrl, plant=plant, trajectory=args.trajectory, n_revolutions=args.revolutions)
            rows.append({"policy": label, **ctrl.params(), **res.summary()})
            continue
        from ..bench.export import record_episode, save_episode
        from ..envs.env import RTRobotEnv
        from ..sim.context import Context

        ctx = Context.from_env_kwargs(plant=plant, trajectory=args.trajectory, n_revolutions=args.revolutions)
        ctx = ctx.with_alpha(args.alpha)  # the task as the controller sees it (the env ignores theta_hat0)
        ep = record_episode(ctrl, env=RTRobotEnv(context=ctx, rigid=plant.rigid))
        save_episode(ep, saves[i], force=args.force)
        summary = {k: v for k, v in ep.summary.items() if k != "rigid"}
        rows.append({"policy": label, **ctrl.params(), **summary, "saved": str(saves[i])})
    if args.json:
        print(json.dumps(rows, indent=2))
        return 0
    table = Table(title=f"Benchmark: {args.trajectory}, alpha={args.alpha}, tau_e={plant.tau_e:.4g} s, "
                        f"tau_m={plant.tau_m:.4g} s{' (rigid)' if plant.rigid else ''}")
    for col in ("policy", "rms_r [m]", "rms_phi [m]", "diverged", "peak |u| [N, N m]"):
        table.add_column(col, justify="left" if col == "policy" else "right")
    def fmt(v: float | None) -> str:
        return "-" if v is None else f"{v:.4e}"

    for r in rows:
        div = f"yes, t={r['divergence_time']:.2f} s" if r["diverged"] else "no"
        table.add_row(r["policy"], fmt(r["rms_r"]), fmt(r["rms_phi"]), div,
                      f"{r['peak_u'][0]:.1f}, {r['peak_u'][1]:.1f}")
    Console().print(table)
    for r in rows:
        if "saved" in r:
            print(f"wrote {r['saved']}")
    return 0
