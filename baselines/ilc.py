"""Learn and ship the ILC yardstick: ``python -m sosmc_gym.baselines.ilc``.

Learns the feedforward of :class:`sosmc_gym.policies.ilc.ILCPolicy` over ``--trials`` trials on the nominal
benchmark plant, prints the metric of every trial, and saves the frozen policy to
``<out>.npz`` with ``<out>.json`` (settings, trial history, wall time, command) beside it.
The output is named explicitly: ``--out PATH`` (no suffix), or ``--ship`` for the shipped
``ilc_sosmc`` in :data:`sosmc_gym.policies.agents.PRETRAINED_DIR` (the package data folder, wherever
the package is installed; nothing depends on the working directory). A shipped file is loaded
only once the manifest lists it: run ``python -m sosmc_gym.commands.manifest --write-manifest`` after
``--ship``. Load a policy with ``sosmc_gym.policies.ilc.ILCPolicy.load(path)``.
"""

from __future__ import annotations

import json
import shlex
import sys
import time
from dataclasses import asdict

from sosmc_gym.argtypes import GAMMA, ArgumentParser, HelpFormatter, float_range, int_range, nonempty_path

#: Name (no suffix) of the shipped ILC policy in the shipped folder (``--ship``).
SHIPPED_NAME = "ilc_sosmc"


def main(argv: list[str] | None = None) -> int:
    """Entry point of ``python -m sosmc_gym.baselines.ilc``."""
    argv = list(sys.argv[1:] if argv is None else argv)
    p = ArgumentParser(prog="python -m sosmc_gym.baselines.ilc", description=__doc__.splitlines()[0],
                       formatter_class=HelpFormatter)
    p.add_argument("--trials", type=int_range(0, 1000), default=10, help="learning trials")
    p.add_argument("--gamma", type=GAMMA, default=0.0, help="adaptation gain of the SOSMC in the loop")
    p.add_argument("--learning-gain", type=float_range(0.0, 1.0, lo_open=True), default=0.9, help="beta")
    p.add_argument("--rho", type=float_range(0.0, 1e6, lo_open=True), default=1e-3, help="relative regularization")
    p.add_argument("--q-cutoff", type=float_range(0.0, 50.0, lo_open=True, hi_open=True, unit="Hz"), default=20.0,
                   help="Q-filter cutoff (below the Nyquist frequency of Ts = 10 ms)")
    p.add_argument("--skip", type=int_range(0, 10**6, unit="samples"), default=25, help="start-up samples not learned")
    out_g = p.add_mutually_exclusive_group(required=True)
    out_g.add_argument("--out", type=nonempty_path, default=None, help="output path (no suffix)")
    out_g.add_argument("--ship", action="store_true",
                       help=f"write {SHIPPED_NAME}.npz/.json into the shipped folder of the installed package")
    args = p.parse_args(argv)

    from sosmc_gym.files import atomic_write
    from sosmc_gym.policies.agents import PRETRAINED_DIR, WRITE_MANIFEST_COMMAND
    from sosmc_gym.policies.ilc import ILCPolicy

    pol = ILCPolicy(gamma=args.gamma, learning_gain=args.learning_gain, rho=args.rho, q_cutoff=args.q_cutoff,
                    skip=args.skip)
    t0 = time.time()
    hist = pol.learn(n_trials=args.trials, verbose=True)
    wall = time.time() - t0
    if args.ship:
        out = PRETRAINED_DIR / SHIPPED_NAME
    else:
        out = args.out.with_suffix("") if args.out.suffix else args.out
    out.parent.mkdir(parents=True, exist_ok=True)
    pol.save(str(out) + ".npz")
    meta = {"name": out.name, "policy": "sosmc_gym.policies.ilc.ILCPolicy", "params": pol.params(),
            "trials": [asdict(t) for t in hist], "learning_wall_time_s": wall,
            "command": "python -m sosmc_gym.baselines.ilc " + " ".join(shlex.quote(a) for a in argv)}
    atomic_write(str(out) + ".json", json.dumps(meta, indent=2))
    print(f"learned in {wall:.1f} s; final rms_r={hist[-1].rms_r:.3e} m, rms_phi={hist[-1].rms_phi:.3e} m; "
          f"saved {out}.npz and {out}.json")
    if args.ship:
        print(f"ship them (update the manifest's SHA-256 entries) with: {WRITE_MANIFEST_COMMAND}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
