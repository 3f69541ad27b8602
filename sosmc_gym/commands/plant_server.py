"""``sosmc-gym plant-server``: the benchmark's simulator in real time over UDP, a stand-in for the RT-robot.

See :mod:`sosmc_gym.deploy.plant_server` and docs/experiments.md (the message format, what a rig driver
must implement to take its place).
"""

from __future__ import annotations

import argparse
import signal
import sys
from typing import Any

from ..argtypes import float_range, int_range, nonempty_str
from ._options import context_file

EXAMPLES = """\
examples:
  sosmc-gym plant-server                              # the nominal task on udp://127.0.0.1:5005
  sosmc-gym plant-server --port 0 --duration 60       # a free port (printed), stop after a minute
  sosmc-gym plant-server --context task.json --port 6000
  sosmc-gym run-experiment --policy sosmc --plant udp://127.0.0.1:5005 --duration 20 --out run1   # its client
"""



def add_arguments(p: argparse.ArgumentParser) -> None:
    """Register the options of ``sosmc-gym plant-server`` on ``p``."""
    p.epilog = EXAMPLES
    p.add_argument("--context", type=context_file, default=None, metavar="FILE.json",
                   help="serve the task of this context file (a Context.to_json file; default: the nominal task)")
    p.add_argument("--host", type=nonempty_str, default="127.0.0.1",
                   help="address to listen on (the server answers only the address a session came from)")
    p.add_argument("--port", type=int_range(0, 65535), default=5005, help="UDP port (0: a free one, printed)")
    p.add_argument("--duration", type=float_range(0.0, 1e7, lo_open=True), default=None, metavar="S",
                   help="stop after S seconds (default: run until SIGINT or SIGTERM)")
    p.add_argument("--idle-timeout", type=float_range(0.0, 3600.0, lo_open=True), default=1.0, metavar="S",
                   help="end a session whose runner sent nothing for S seconds [s]")
    p.add_argument("--sessions", type=int_range(1, 10**9), default=None, metavar="N",
                   help="stop after N sessions (default: no limit)")
    p.add_argument("--rigid", action="store_true", help="simulate without motor dynamics (f = u)")
    p.add_argument("--rt-priority", type=int_range(1, 99), default=None, metavar="N",
                   help="run under the real-time scheduler, SCHED_FIFO priority N (Linux; root or CAP_SYS_NICE): "
                        "other processes then do not delay the samples (default: the normal scheduler)")


def run(args: argparse.Namespace) -> int:
    """Serve until the duration, the sessions, SIGINT or SIGTERM; print the counters; returns 0."""
    from ..deploy.plant_server import PlantServer

    stop: list[int] = []

    def on_signal(signum: int, frame: Any) -> None:
        stop.append(signum)

    if args.rt_priority is not None:
        from ..deploy.plant_server import set_rt_priority

        print(f"plant-server: {set_rt_priority(args.rt_priority)}", file=sys.stderr, flush=True)
    old = {s: signal.signal(s, on_signal) for s in (signal.SIGINT, signal.SIGTERM)}
    try:
        with PlantServer(args.context, host=args.host, port=args.port, idle_timeout=args.idle_timeout,
                         rigid=args.rigid) as server:  # fmt: skip
            host, port = server.address
            task = "nominal" if args.context is None else "context file"
            print(f"plant-server: listening on udp://{host}:{port} (Ts = {server.core.Ts:g} s, {task} task, "
                  f"context id {server.context_id:#018x})", flush=True)  # fmt: skip
            counters = server.serve(duration=args.duration, stop=lambda: bool(stop), max_sessions=args.sessions,
                                    announce=lambda m: print(f"plant-server: {m}", file=sys.stderr, flush=True))
    finally:
        for s, handler in old.items():
            signal.signal(s, handler)
    why = f"stopped by {signal.Signals(stop[0]).name}" if stop else "done"
    print(f"plant-server: {why}: {counters.line()}", flush=True)
    return 0
