"""Real-time latency of the experiment runner against the plant server on localhost (issue 34).

For each policy: a ``sosmc-gym plant-server`` subprocess on 127.0.0.1 (a free port, one session), the runner
in this process (``sosmc_gym.deploy.runner.run_experiment``, ``--plant udp://127.0.0.1:PORT``) for
``--duration`` seconds, then the offline episode of the same task and horizon (the same runner without a
clock: every command on time; for a reference controller that is ``sosmc_gym.evaluate``'s episode bit for
bit, tests/test_deploy_runtime.py). Printed per policy: compute latency p50/p99/max, period jitter, missed
deadlines (steps the plant ran on a held command), the command's round trip, the server's counters, and the
real-time RMS next to the offline RMS.

The default policies are the reference controller ``sosmc`` and the exported best residual agent
(``ppo_residual_sosmc_suite2_turning_wide``, exported with ``sosmc-gym export`` into a temporary folder; needs
the ``deploy`` extra, else it is skipped with a notice). The last line is the last policy's
``compute p99 X ms, missed deadlines N of M``.

Not a test: the numbers depend on the machine and its load (the load average is printed first).

    python benchmarks/experiment_latency.py                     # 20 s per policy
    python benchmarks/experiment_latency.py --duration 600      # the issue's 10-minute run
    python benchmarks/experiment_latency.py --policy kelly --policy sosmc
"""

from __future__ import annotations

import argparse
import contextlib
import ctypes
import ctypes.util
import os
import signal
import subprocess
import sys
import tempfile
from pathlib import Path

BEST_AGENT = "ppo_residual_sosmc_suite2_turning_wide"


def _die_with_parent() -> None:  # pragma: no cover - runs in the child
    """The server subprocess ends when this process does (Linux: PR_SET_PDEATHSIG)."""
    with contextlib.suppress(OSError, AttributeError):
        libc = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6", use_errno=True)
        libc.prctl(1, int(signal.SIGKILL), 0, 0, 0)


def start_server(duration: float, context: str | None, rt_priority: int | None) -> tuple[subprocess.Popen, int]:
    """A plant server on a free localhost port for one session (it stops by itself after ``duration``)."""
    cmd = [sys.executable, "-m", "sosmc_gym.cli", "plant-server", "--port", "0", "--sessions", "1",
           "--duration", str(duration)] + (["--context", context] if context else [])  # fmt: skip
    if rt_priority is not None:
        cmd += ["--rt-priority", str(rt_priority)]
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True,
                            preexec_fn=_die_with_parent if sys.platform.startswith("linux") else None)  # fmt: skip
    line = proc.stdout.readline() if proc.stdout else ""
    if "udp://127.0.0.1:" not in line:
        proc.kill()
        raise SystemExit(f"the plant server did not start: {line!r}")
    return proc, int(line.split("udp://127.0.0.1:")[1].split()[0])


def rel(a: float | None, b: float | None) -> str:
    if a is None or b is None:
        return "-"
    return f"{100.0 * (a - b) / b:+.2f} %"


def main(argv: list[str] | None = None) -> int:
    from sosmc_gym.deploy.runner import run_experiment
    from sosmc_gym.sim.context import Context, read_context_file

    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--duration", type=float, default=20.0, help="seconds per policy (the issue's run: 600)")
    p.add_argument("--policy", action="append", default=None,
                   help="a reference controller, a shipped agent, an export folder (repeatable; default: sosmc and "
                        f"the export of {BEST_AGENT})")  # fmt: skip
    p.add_argument("--context", default=None, help="a context file (default: the nominal task)")
    p.add_argument("--rt-priority", type=int, default=None, metavar="N",
                   help="run the server and the runner under SCHED_FIFO priority N (root or CAP_SYS_NICE)")
    args = p.parse_args(argv)
    if not 0 < args.duration <= 1e4:
        p.error("--duration must be in (0, 10000] s")
    ctx = Context() if args.context is None else read_context_file(args.context)
    if args.rt_priority is not None:
        print(f"server and runner loop: SCHED_FIFO priority {args.rt_priority}")
    load = os.getloadavg()
    print(f"machine: {os.cpu_count()} CPUs, load average {load[0]:.1f} / {load[1]:.1f} / {load[2]:.1f} "
          "(1 / 5 / 15 min)")  # fmt: skip
    with tempfile.TemporaryDirectory(prefix="experiment-latency-") as tmp:
        policies = args.policy
        if policies is None:
            policies = ["sosmc"]
            try:
                from sosmc_gym.deploy.export import export_policy

                folder = Path(tmp) / "export"
                export_policy(BEST_AGENT, folder)
                policies.append(str(folder))
                print(f"exported {BEST_AGENT} to {folder}")
            except (ImportError, ValueError) as exc:
                print(f"skipped the exported agent: {exc}")
        last = ""
        for i, pol in enumerate(policies):
            proc, port = start_server(args.duration + 120.0, args.context, args.rt_priority)
            try:
                rep = run_experiment(pol, f"udp://127.0.0.1:{port}", args.duration, Path(tmp) / f"rt{i}", context=ctx,
                                     rt_priority=args.rt_priority)  # fmt: skip
                server_out, _ = proc.communicate(timeout=120)
            finally:
                if proc.poll() is None:
                    proc.kill()
                proc.wait()
            off = run_experiment(pol, "sim", args.duration, Path(tmp) / f"off{i}", context=ctx, realtime=False)
            lines = rep.lines()
            print()
            print("\n".join(lines[:-1]))
            print(server_out.strip().splitlines()[-1] if server_out.strip() else "plant-server: no output")
            if off.rms_r is not None:
                print(f"offline: rms_r = {off.rms_r:.4e} m, rms_phi = {off.rms_phi:.4e} m; real time vs offline: "
                      f"rms_r {rel(rep.rms_r, off.rms_r)}, rms_phi {rel(rep.rms_phi, off.rms_phi)}")  # fmt: skip
            last = lines[-1]
            print(last)
    return 0


if __name__ == "__main__":
    sys.exit(main())
