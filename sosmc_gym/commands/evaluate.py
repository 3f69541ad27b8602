"""``sosmc-gym evaluate``: reference controllers on the nominal benchmark, or on the task of a context file."""

from __future__ import annotations

import argparse
import json
import re
from pathlib import Path
from typing import Any

from ..argtypes import ALPHA, GAMMA, REVOLUTIONS, TAU_E, TAU_M, nonempty_path, nonempty_str
from ..controllers import CONTROLLERS, make_controller
from ..envs.evaluation import evaluate
from ..errors import SosmcError
from ..sim.params import PlantParams
from ..sim.trajectories import TRAJECTORIES
from ..tables import PrintedTable, print_table
from ._options import context_file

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
    p.add_argument("--context", type=context_file, default=None, metavar="FILE.json",
                   help="run on the task of this context file (a Context.to_json file: plant, motors, friction, "
                        "disturbance, delay, path, ...; the controllers start from its theta_hat0); not with "
                        "--tau-e, --tau-m, --rigid, --trajectory, --revolutions (default: the benchmark)")  # fmt: skip
    p.add_argument("--alpha", type=ALPHA, default=None,
                   help="initial-estimate scale theta_hat(0) = alpha * nominal (default 1, or the context's)")
    p.add_argument("--tau-e", type=TAU_E, default=None,
                   help="motor electrical time constant [s] (varies L; default: Table 2, 2.5 ms)")
    p.add_argument("--tau-m", type=TAU_M, default=None,
                   help="motor mechanical time constant [s] (varies k_m; default: Table 2, 8.8 ms)")
    p.add_argument("--rigid", action="store_true", help="simulate without motor dynamics (f = u)")
    p.add_argument("--trajectory", type=nonempty_str, default=None, metavar="NAME",
                   help=f"desired path, one of: {', '.join(sorted(TRAJECTORIES))} (default: circle)")
    p.add_argument("--revolutions", type=REVOLUTIONS, default=None,
                   help="episode length in revolutions (default: 2)")
    p.add_argument("--json", action="store_true", help="print JSON instead of a table")
    p.add_argument("--save", type=nonempty_path, default=None, metavar="FILE",
                   help="write each episode's full time series (t, q, q_dot, q_d and derivatives, u, f, theta_hat, "
                        "s, s_dot, the context, provenance) to FILE; the suffix picks the format: .mat, .npz, .csv "
                        ".parquet; with several controllers FILE-<policy>.<suffix> each (default: no file)")
    p.add_argument("--force", action="store_true", help="with --save: replace existing files (atomically)")



def context_from_args(args: argparse.Namespace) -> Any:
    """The task the options select: ``--context`` (with ``--alpha`` applied), or the older options' task."""
    from ..sim.context import Context

    if args.context is not None:
        options = (("--tau-e", args.tau_e), ("--tau-m", args.tau_m), ("--rigid", args.rigid or None),
                   ("--trajectory", args.trajectory), ("--revolutions", args.revolutions))  # fmt: skip
        given = [opt for opt, value in options if value is not None]
        if given:
            raise SosmcError(f"--context holds the whole task: give {given} in the context file instead")
        return args.context if args.alpha is None else args.context.with_alpha(args.alpha)
    plant = PlantParams()
    if args.tau_e is not None:
        plant = plant.with_tau_e(args.tau_e)
    if args.tau_m is not None:
        plant = plant.with_tau_m(args.tau_m)
    ctx = Context.from_env_kwargs(plant=plant, trajectory=args.trajectory or "circle",
                                  n_revolutions=2.0 if args.revolutions is None else args.revolutions)  # fmt: skip
    return ctx.with_alpha(1.0 if args.alpha is None else args.alpha)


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
    from ..envs.env import RTRobotEnv

    ctx = context_from_args(args)
    jobs = jobs_from_args(args)
    saves = save_paths(args.save, [label for label, _, _ in jobs], args.force) if args.save is not None else None
    if args.force and args.save is None:
        raise SosmcError("--force applies to --save only (nothing else is written)")
    rows = []
    for i, (label, name, kw) in enumerate(jobs):
        alpha = 1.0 if ctx.alpha is None else ctx.alpha  # for the printed settings; theta_hat0 decides
        ctrl = make_controller(name, alpha=alpha, theta_hat0=ctx.theta_hat0, **kw)  # bind_env: Ts, u_max
        if saves is None:
            res = evaluate(ctrl, env=RTRobotEnv(context=ctx, rigid=args.rigid))
            rows.append({"policy": label, **ctrl.params(), "theta_hat0": list(ctx.theta_hat0), **res.summary()})
            continue
        from ..bench.export import record_episode, save_episode

        ep = record_episode(ctrl, env=RTRobotEnv(context=ctx, rigid=args.rigid))
        save_episode(ep, saves[i], force=args.force)
        summary = {k: v for k, v in ep.summary.items() if k != "rigid"}
        rows.append({"policy": label, **ctrl.params(), "theta_hat0": list(ctx.theta_hat0), **summary,
                     "saved": str(saves[i])})  # fmt: skip
    if args.json:
        print(json.dumps(rows, indent=2))
        return 0
    task = "context file" if args.context is not None else (args.trajectory or "circle")
    est = f"alpha={ctx.alpha:g}" if ctx.alpha is not None else f"theta_hat0={list(ctx.theta_hat0)}"
    title = (f"Benchmark: {task}, {est}, tau_e={ctx.motor_r.tau_e:.4g} s, "
             f"tau_m={ctx.motor_r.tau_m:.4g} s{' (rigid)' if args.rigid else ''}")

    def fmt(v: float | None) -> str:
        return "-" if v is None else f"{v:.4e}"

    cells = [[r["policy"], fmt(r["rms_r"]), fmt(r["rms_phi"]),
              f"yes, t={r['divergence_time']:.2f} s" if r["diverged"] else "no",
              f"{r['peak_u'][0]:.1f}, {r['peak_u'][1]:.1f}"] for r in rows]  # fmt: skip
    header = ["policy", "rms_r [m]", "rms_phi [m]", "diverged", "peak |u| [N, N m]"]
    print_table(PrintedTable(header, cells, title=title, key=(0,)))  # one block per policy where it is narrow
    for r in rows:
        if "saved" in r:
            print(f"wrote {r['saved']}")
    return 0
