"""``sosmc-gym plot``: diagnostic plots of one episode of a reference controller or a trained agent.

The episode options (:func:`add_episode_arguments`, :func:`episode_from_args`) are shared
with ``sosmc-gym video``.
"""

from __future__ import annotations

import argparse
import contextlib
import io
import sys
from pathlib import Path
from typing import Any

from ..argtypes import ALPHA, GAMMA, REVOLUTIONS, SEED, TAU_E, TAU_M, float_range, int_range, nonempty_path
from ..controllers import CONTROLLERS, ReferenceController, make_controller
from ..errors import SosmcError
from ..sim.params import PlantParams
from ..sim.trajectories import TRAJECTORIES

EXAMPLES = """\
examples:
  sosmc-gym plot                                   # adaptive SOSMC, gamma=100, on the circle
  sosmc-gym plot --policy kelly --out kelly.png
  sosmc-gym plot --policy sosmc --gamma 0 --alpha 0.6 --tau-e 0.005
  sosmc-gym plot --policy ppo_residual_sosmc_suite2_turning       # a shipped agent: its residual and base command too
  sosmc-gym plot --policy logs/ppo/RTRobotResidual-v0_1/RTRobotResidual-v0.zip   # an RL Zoo model
"""


def add_episode_arguments(p: argparse.ArgumentParser, default_policy: str = "sosmc") -> None:
    """Options that choose the policy, the plant and the path of one episode."""
    g = p.add_argument_group("episode")
    g.add_argument("--policy", "-p", default=default_policy, metavar="NAME",
                   help=f"reference controller, one of: {', '.join(sorted(CONTROLLERS))}; or a trained agent: a "
                        "shipped agent's name (e.g. ppo_residual_sosmc_suite2_turning) or a model file PATH.zip "
                        "(sosmc-gym train's, or a plain SB3 / RL Zoo model; WARNING: loading a model unpickles it: "
                        "trusted files only)")  # fmt: skip
    g.add_argument("--env", default=None, metavar="ID",
                   help="the registered id a --policy model without sosmc-gym metadata was trained on "
                        "(default: the task its observation space fits)")
    g.add_argument("--gamma", type=GAMMA, default=None,
                   help="adaptation gain scale, Gamma = gamma diag(10, 1, 1) (default: the controller's own)")
    g.add_argument("--alpha", type=ALPHA, default=1.0,
                   help="initial-estimate scale, theta_hat(0) = alpha [15, 5, 25/3]")
    g.add_argument("--trajectory", "-t", default="circle", metavar="NAME",
                   help=f"desired path, one of: {', '.join(sorted(TRAJECTORIES))}")
    g.add_argument("--revolutions", type=REVOLUTIONS, default=2.0, help="episode length in revolutions of the path")
    g.add_argument("--tau-e", type=TAU_E, default=None, metavar="S",
                   help="motor electrical time constant [s], varies L (default: Table 2, 2.5 ms)")
    g.add_argument("--tau-m", type=TAU_M, default=None, metavar="S",
                   help="motor mechanical time constant [s], varies k_m (default: Table 2, 8.8 ms)")
    g.add_argument("--rigid", action="store_true", help="simulate without motor dynamics (f = u)")
    g.add_argument("--seed", type=SEED, default=0, help="seed of env.reset (matters only with measurement noise)")


def episode_from_args(args: argparse.Namespace) -> tuple[ReferenceController, dict[str, Any]]:
    """The controller and the environment arguments the episode options describe.

    Raises
    ------
    ValueError
        For an unknown controller or trajectory name (the message lists the valid ones)
        or an invalid number.
    """
    if args.trajectory not in TRAJECTORIES:
        raise SosmcError(f"Unknown trajectory {args.trajectory!r}. Available: {sorted(TRAJECTORIES)}")
    if args.policy in CONTROLLERS:
        if getattr(args, "env", None) is not None:
            raise SosmcError(f"--env names the task of a trained agent's model file, not of {args.policy!r}")
        kwargs: dict[str, Any] = {"alpha": args.alpha}
        if args.gamma is not None:
            if args.policy == "pd":
                raise SosmcError("--gamma does not apply to 'pd' (no adaptation)")
            kwargs["gamma"] = args.gamma
        controller: Any = make_controller(args.policy, **kwargs)  # --gamma overrides a name's fixed gamma
    else:
        controller = load_agent_policy(args.policy, getattr(args, "env", None), args.alpha)
        if args.gamma is not None:
            raise SosmcError("--gamma does not apply to a trained agent (its base controller keeps its training gain)")
    plant = PlantParams(rigid=args.rigid)
    if args.tau_e is not None:
        plant = plant.with_tau_e(args.tau_e)
    if args.tau_m is not None:
        plant = plant.with_tau_m(args.tau_m)
    env_kwargs = {"plant": plant, "trajectory": args.trajectory, "n_revolutions": args.revolutions}
    return controller, env_kwargs


def load_agent_policy(text: str, env_id: str | None = None, alpha: float = 1.0) -> Any:
    """The trained agent ``--policy TEXT`` names: a shipped agent's bare name, or a model file.

    A model file with its ``.json`` metadata beside it is loaded with
    :func:`~sosmc_gym.policies.agents.load_agent`; without metadata (plain SB3, RL Zoo) with
    :func:`~sosmc_gym.policies.agents.load_sb3_artefact` (the task of its spaces or ``env_id``, its
    ``vecnormalize.pkl`` applied). ``alpha`` is a residual agent's base-controller estimate scale [1].

    Raises
    ------
    SosmcError
        An unknown name (listing the controllers and shipped agents), a missing file, a file that is not
        an SB3 model, an unknown ``env_id``: one line.
    """
    from pathlib import Path

    from ..policies import agents

    if agents.is_shipped_name(text):
        if text not in agents.shipped_agent_names():
            raise SosmcError(f"Unknown controller {text!r}. Available: {sorted(CONTROLLERS)}; nor a shipped agent: "
                             f"{agents.shipped_agent_names()} (a model file is a path ending in .zip)")
        if env_id is not None:
            raise SosmcError(f"--env names the task of a model file without metadata, not of the shipped {text!r}")
        return agents.load_agent(text, base_alpha=alpha)
    path = Path(text).expanduser()
    if not path.is_file():
        raise SosmcError(f"policy model file not found: {text}")
    if agents.metadata_path(path).exists():
        agent = agents.load_agent(path, base_alpha=alpha)
        if env_id is not None:
            agents.infer_task(agent.model, path, env_id)
        return agent
    agent = agents.load_sb3_artefact(path, env_id, announce=lambda m: print(m, file=sys.stderr))
    if agent.is_residual:
        agent.base_alpha = alpha
    return agent


def add_arguments(p: argparse.ArgumentParser) -> None:
    """Register the options of ``sosmc-gym plot`` on ``p``."""
    p.epilog = EXAMPLES
    add_episode_arguments(p)
    g = p.add_argument_group("output")
    g.add_argument("--out", "-o", type=nonempty_path, default="episode.png", metavar="FILE",
                   help="figure file; the suffix picks the format: .png, .pdf or .svg")
    g.add_argument("--force", action="store_true", help="replace an existing --out file (default: refuse it)")
    g.add_argument("--dpi", type=int_range(10, 400), default=110, help="resolution of PNG output [dots per inch]")
    g.add_argument("--error-gain", type=float_range(0.0, 1e6, lo_open=True), default=None, metavar="G",
                   help="magnification of the tracking error in the xy panel (default: automatic, 1-2-5 steps)")


def check_new_output(path: Path, force: bool) -> Path:
    """Refuse an existing ``--out`` file unless ``force`` (checked before the episode runs)."""
    if path.exists() and not force:
        raise SosmcError(f"--out {str(path)!r} exists; choose another name or pass --force to replace it")
    return path


def write_output(path: Path, data: bytes, force: bool) -> Path:
    """Write a finished ``--out`` file whole (:func:`~sosmc_gym.bench.export.write_new`).

    The bytes go to a temporary file beside ``path``, linked to the name only if it is still free (or, with
    ``force``, renamed over it): an interrupted or failed run leaves no partial file at ``path``.
    """
    from ..bench.export import write_new

    try:
        return write_new(path, data, force=force)
    except SosmcError:  # the name was free when the run started
        raise SosmcError(f"--out {str(path)!r} appeared while this run was writing it (another run?); nothing "
                         "was written: choose another name or pass --force to replace it") from None


def run(args: argparse.Namespace) -> int:
    """Simulate one episode with the controller's internals recorded and write the figure; returns 0."""
    from rich.console import Console

    from ..bench.plotting import PLOT_FORMATS, check_output_path, plot_episode, rollout_with_internals

    controller, env_kwargs = episode_from_args(args)
    out = check_new_output(check_output_path(args.out, PLOT_FORMATS), args.force)  # fail before simulating
    if args.error_gain is not None and not args.error_gain > 0:
        raise SosmcError(f"--error-gain must be > 0, got {args.error_gain!r}")
    console = Console(stderr=True)  # stdout keeps only the results
    busy = console.status(f"simulating {args.policy} and drawing the figure ...".replace("[", "\\["))
    with busy if console.is_terminal else contextlib.nullcontext():
        ro = rollout_with_internals(controller, seed=args.seed, **env_kwargs)
        buf = io.BytesIO()  # drawn whole, then written at once: never a partial file at --out
        plot_episode(ro, error_gain=args.error_gain).savefig(buf, format=out.suffix.lower()[1:], dpi=args.dpi)
        path = write_output(out, buf.getvalue(), args.force)
    res = ro.result
    if res.diverged:
        summary = f"diverged at t = {res.divergence_time:.2f} s ({res.reason})"
    elif res.rms_r is not None and res.rms_phi is not None:
        summary = f"rms_r = {res.rms_r:.3e} m, rms_phi = {res.rms_phi:.3e} m"
    else:
        summary = "episode not finished"
    print(f"{ro.label}: {summary}")
    print(f"wrote {path}")
    return 0
