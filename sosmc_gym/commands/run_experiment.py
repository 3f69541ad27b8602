"""``sosmc-gym run-experiment``: a policy against a plant (the simulator, the plant server or a rig) on the
wall clock, with deadline monitoring, logged as a control experiment.

See :mod:`sosmc_gym.deploy.runner` and docs/experiments.md (the log formats, how to read the latency report).
Exit status: 0 when the run ended (its horizon, a divergence, or the plant ended the session), 1 when the
plant fell silent or the policy raised (one line on stderr; the log up to that sample is written), 2 for bad
options (nothing is run), 130 on Ctrl-C or SIGTERM (the log up to then is written).
"""

from __future__ import annotations

import argparse
import signal
import sys
from typing import Any

from ..argtypes import float_range, int_range, nonempty_path, nonempty_str
from ._options import context_file

EXAMPLES = """\
examples:
  sosmc-gym run-experiment --policy sosmc --plant sim --duration 10 --out run1
  sosmc-gym plant-server --port 5005 &
  sosmc-gym run-experiment --policy kelly --plant udp://127.0.0.1:5005 --duration 20 --out run2
  sosmc-gym run-experiment --policy exported/ --plant udp://127.0.0.1:5005 --duration 600 --out run3
"""



def add_arguments(p: argparse.ArgumentParser) -> None:
    """Register the options of ``sosmc-gym run-experiment`` on ``p``."""
    from ..controllers import CONTROLLERS

    p.epilog = EXAMPLES
    p.add_argument("--policy", "-p", type=nonempty_str, default="sosmc", metavar="X",
                   help="an export folder (sosmc-gym export), a reference controller "
                        f"({', '.join(sorted(CONTROLLERS))}), a shipped agent's name or a model file PATH.zip "
                        "(loading a model unpickles it: trusted files only)")  # fmt: skip
    p.add_argument("--plant", type=nonempty_str, default="sim", metavar="sim|udp://HOST:PORT",
                   help="'sim': the simulator in this process on the wall clock; udp://HOST:PORT: a plant server or "
                        "a rig driver")  # fmt: skip
    p.add_argument("--duration", type=float_range(0.0, 1e4, lo_open=True), default=10.0, metavar="S",
                   help="length of the run [s] (round(S / Ts) steps; at most 10**6)")
    p.add_argument("--out", "-o", type=nonempty_path, required=True, metavar="DIR",
                   help="log directory (log.mat, log.npz, log.csv, episode.png, summary.json); claimed exclusively")
    p.add_argument("--force", action="store_true", help="overwrite a previous result in --out")
    p.add_argument("--context", type=context_file, default=None, metavar="FILE.json",
                   help="the task (a Context.to_json file; default: the nominal task); a udp plant must serve the "
                        "same one")  # fmt: skip
    p.add_argument("--timeout", type=float_range(0.0, 3600.0, lo_open=True), default=2.0, metavar="S",
                   help="a udp plant that sends no measurement for S seconds is silent: the run ends [s]")
    p.add_argument("--rt-priority", type=int_range(1, 99), default=None, metavar="N",
                   help="run under the real-time scheduler, SCHED_FIFO priority N (Linux; root or CAP_SYS_NICE): "
                        "other processes then do not delay the loop (default: the normal scheduler)")


def run(args: argparse.Namespace) -> int:
    """Run the experiment, print the latency report and write the log; returns the exit status."""
    from ..deploy.runner import run_experiment

    def on_term(signum: int, frame: Any) -> None:
        raise KeyboardInterrupt

    old = signal.signal(signal.SIGTERM, on_term)
    try:
        report = run_experiment(args.policy, args.plant, args.duration, args.out, context=args.context,
                                timeout=args.timeout, force=args.force, rt_priority=args.rt_priority,
                                announce=lambda m: print(f"run-experiment: {m}", file=sys.stderr, flush=True))
    finally:
        signal.signal(signal.SIGTERM, old)
    for line in report.lines():
        print(line)
    print(f"wrote {report.out}")
    if report.status == "interrupted":
        print(f"sosmc-gym run-experiment: interrupted; the log up to then is in {report.out}", file=sys.stderr)
        return 130
    if report.status in ("plant silent", "policy error"):
        print(f"sosmc-gym run-experiment: error: {report.error}; the log up to then is in {report.out}",
              file=sys.stderr)
        return 1
    return 0
