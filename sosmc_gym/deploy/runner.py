"""The experiment runner: a policy against a plant on the wall clock, logged as a control experiment.

``sosmc-gym run-experiment --policy X --plant sim|udp://HOST:PORT --duration S --out DIR`` (and
:func:`run_experiment`) closes the loop at ``1 / Ts``:

- ``--plant sim``: the simulator in this process (:class:`~sosmc_gym.deploy.plant_server.PlantCore`, the
  benchmark's physics), released on absolute :func:`time.perf_counter` deadlines ``t0 + k Ts``; a command
  computed after its deadline is a missed deadline, and the plant holds the last command over that step, as
  the plant server does (:class:`SimLink`).
- ``--plant udp://HOST:PORT``: a plant server or a rig driver (:mod:`~sosmc_gym.deploy.protocol`); the plant
  owns the clock, the runner answers each measurement with its command and logs what the plant reports: the
  held (ZOH) steps are the missed deadlines, the echo gives the command's round trip (:class:`UdpLink`).

Per step it records the compute latency (from the measurement's arrival to the command's dispatch), the
sample's period and lateness, whether the step ran on a held command, the round trip and the loop delay;
:class:`Report` summarizes them (p50, p99, max). The log (``log.mat``, ``log.npz``, ``log.csv``, the
diagnostic plot ``episode.png`` and ``summary.json``) is written atomically into an exclusively claimed
directory (:mod:`sosmc_gym.files`), also when the run is interrupted (Ctrl-C), the plant falls silent or the
policy raises: the log then holds every sample up to that point and ``summary.json`` says why it stopped.
"""

from __future__ import annotations

import contextlib
import csv
import io
import json
import math
import socket
import time
import urllib.parse
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ..bench.export import json_ready
from ..errors import SosmcError
from ..sim.context import Context
from . import protocol as P
from .plant_server import SPIN, PlantCore, realtime_scheduling, with_horizon

#: Default time the runner waits for a measurement before it calls the plant silent [s].
TIMEOUT = 2.0
#: Interval of the HELLO retransmissions until measurement 0 arrives [s].
HELLO_INTERVAL = 0.1
#: Version of the log layout (stored in every log file).
LOG_VERSION = 1

#: The log's columns: name -> (unit, meaning). One row per sample ``k = 0 .. K``.
LOG_COLUMNS: dict[str, tuple[str, str]] = {
    "k": ("1", "sample index"),
    "t": ("s", "sample time k Ts"),
    "t_wall": ("s", "runner clock when the measurement was available, from measurement 0"),
    "r": ("m", "measured r"),
    "phi": ("rad", "measured phi"),
    "r_dot": ("m/s", "measured r_dot"),
    "phi_dot": ("rad/s", "measured phi_dot"),
    "r_d": ("m", "desired r"),
    "phi_d": ("rad", "desired phi"),
    "r_dot_d": ("m/s", "desired r_dot"),
    "phi_dot_d": ("rad/s", "desired phi_dot"),
    "r_ddot_d": ("m/s^2", "desired r_ddot"),
    "phi_ddot_d": ("rad/s^2", "desired phi_ddot"),
    "e_r": ("m", "r_d - r (measured)"),
    "e_phi": ("m", "r_d (phi_d - phi) (measured)"),
    "u_r": ("N", "command sent for sample k; NaN if none"),
    "u_phi": ("N m", "command sent for sample k; NaN if none"),
    "u_applied_r": ("N", "command the plant applied over [t_k, t_k+1] (after its limit); NaN if unknown"),
    "u_applied_phi": ("N m", "command the plant applied over [t_k, t_k+1]; NaN if unknown"),
    "f_r": ("N", "motor force at t_k (simulated plant only; else NaN)"),
    "f_phi": ("N m", "motor torque at t_k (simulated plant only; else NaN)"),
    "held": ("1", "1 if the step from k ran on the held command (missed deadline, ZOH); NaN at the last row"),
    "compute": ("s", "compute latency: measurement available -> command sent"),
    "period": ("s", "t_wall[k] - t_wall[k-1]"),
    "lateness": ("s", "t_wall[k] - k Ts (how late the sample was available)"),
    "rtt": ("s", "udp: the command's round trip (sent -> acknowledged, less the plant's hold); NaN for sim"),
    "loop_delay": ("s", "sim: the compute latency; udp: rtt + compute latency"),
}


class LinkError(SosmcError):
    """The plant cannot be reached, fell silent, or refused the session."""


class PlantStopped(Exception):
    """The plant ended the session (BYE) before the horizon: the run ends at its last sample."""


# ---------------------------------------------------------------------------
# the log


class Log:
    """The rows of a run, filled by a link (:class:`SimLink`, :class:`UdpLink`)."""

    def __init__(self, context: Context, n_steps: int) -> None:
        self.context = context
        self.n_steps = int(n_steps)
        self.table = context.trajectory().reference_table(context.Ts, self.n_steps)
        self.rows: list[dict[str, float]] = []
        self.lost = 0  #: measurements that never arrived (udp)
        self.diverged = False
        self.ended = ""  #: why the plant ended the run ("" while it runs)

    def sample(self, k: int, t_wall: float, y: Any, f: Any = None) -> np.ndarray:
        """Record measurement ``y`` of sample ``k``; returns the observation (:mod:`sosmc_gym.sim.kernel` layout)."""
        from ..sim.kernel import N_OBS, observation_into

        ref = self.table[k]
        m = np.asarray(y, dtype=np.float64)
        obs = np.zeros(N_OBS, dtype=np.float32)
        observation_into(m, ref, obs)
        Ts = self.context.Ts
        prev = self.rows[-1]["t_wall"] if self.rows else math.nan
        nan = math.nan
        f2 = (nan, nan) if f is None else (float(f[0]), float(f[1]))
        self.rows.append({
            "k": k, "t": k * Ts, "t_wall": t_wall, "r": m[0], "phi": m[1], "r_dot": m[2], "phi_dot": m[3],
            "r_d": ref[0], "phi_d": ref[1], "r_dot_d": ref[2], "phi_dot_d": ref[3], "r_ddot_d": ref[4],
            "phi_ddot_d": ref[5], "e_r": ref[0] - m[0], "e_phi": ref[0] * (ref[1] - m[1]), "u_r": nan, "u_phi": nan,
            "u_applied_r": nan, "u_applied_phi": nan, "f_r": f2[0], "f_phi": f2[1], "held": nan, "compute": nan,
            "period": t_wall - prev, "lateness": t_wall - k * Ts, "rtt": nan, "loop_delay": nan,
        })  # fmt: skip
        return obs

    def command(self, u: Any, compute: float) -> None:
        """Record the command sent for the last sample and its compute latency [s]."""
        row = self.rows[-1]
        row["u_r"], row["u_phi"] = float(u[0]), float(u[1])
        row["compute"] = compute
        row["loop_delay"] = compute

    def step(self, applied: Any, held: bool, rtt: float = math.nan) -> None:
        """Record what the plant did over the step from the last sample."""
        row = self.rows[-1]
        row["u_applied_r"], row["u_applied_phi"] = float(applied[0]), float(applied[1])
        row["held"] = 1.0 if held else 0.0
        if math.isfinite(rtt):
            row["rtt"] = rtt
            row["loop_delay"] = rtt + row["compute"]

    def columns(self) -> dict[str, np.ndarray]:
        """The log as columns (:data:`LOG_COLUMNS` order); ``k`` as int64."""
        out = {}
        for name in LOG_COLUMNS:
            a = np.array([r[name] for r in self.rows], dtype=np.float64)
            out[name] = a.astype(np.int64) if name == "k" else a
        return out


# ---------------------------------------------------------------------------
# the links: where the measurements come from and the commands go


def _sleep_until(t: float, clock: Callable[[], float] = time.perf_counter) -> None:
    """Sleep until ``clock() >= t``: :func:`time.sleep` to :data:`SPIN` before it, then a busy wait."""
    while True:
        left = t - clock()
        if left <= 0:
            return
        if left > SPIN:
            time.sleep(left - SPIN)


class SimLink:
    """The simulated plant in this process, released on the wall clock (``realtime=False``: as fast as it runs,
    every command on time; deterministic)."""

    kind = "sim"

    def __init__(self, context: Context, n_steps: int, log: Log, realtime: bool = True, rigid: bool = False) -> None:
        self.core = PlantCore(context, rigid=rigid)
        self.n_steps = int(n_steps)
        self.log = log
        self.realtime = realtime
        self.k = 0
        self.done = False
        self._t0 = 0.0
        self._t_avail = 0.0

    def _f(self) -> np.ndarray:
        return self.core.env.state[4:6]

    def first(self) -> np.ndarray:
        """Start the plant; measurement 0 as an observation."""
        y = self.core.start(self.n_steps)
        self._t0 = self._t_avail = time.perf_counter()
        self.done = self.core.done
        return self.log.sample(0, 0.0, y, self._f())

    def exchange(self, u: Any) -> np.ndarray:
        """Send the command of the current sample; the next sample's observation (at its time)."""
        t_call = time.perf_counter()
        self.log.command(u, t_call - self._t_avail)
        deadline = self._t0 + (self.k + 1) * self.core.Ts
        on_time = not self.realtime or t_call <= deadline
        y, flags = self.core.step(u if on_time else None)  # a missed deadline: the plant held the last command
        self.log.step(self.core.applied, bool(flags & P.FLAG_HELD))
        if self.realtime:
            _sleep_until(deadline)
        self._t_avail = time.perf_counter()
        self.k += 1
        self.done = self.core.done
        if flags & P.FLAG_DIVERGED:
            self.log.diverged = True
            self.log.ended = "diverged"
        elif self.done:
            self.log.ended = "horizon"
        return self.log.sample(self.k, self._t_avail - self._t0, y, self._f())

    def close(self) -> None:
        """Nothing to release."""


def parse_plant(text: str) -> tuple[str, int] | None:
    """``--plant``: None for ``sim``, else ``(host, port)`` of ``udp://HOST:PORT`` (IPv6 in brackets).

    Raises
    ------
    SosmcError
        Anything else, a port outside 1 .. 65535, a host that does not resolve.
    """
    if text == "sim":
        return None
    url = urllib.parse.urlsplit(text)
    if url.scheme != "udp" or not url.netloc or url.path not in ("", "/") or url.query or url.fragment:
        raise SosmcError(f"--plant must be 'sim' or udp://HOST:PORT, got {text!r}")
    try:
        host, port = url.hostname, url.port
    except ValueError:
        raise SosmcError(f"--plant {text!r}: the port must be an integer in 1 .. 65535") from None
    if not host or port is None or not 1 <= port <= 65535:
        raise SosmcError(f"--plant {text!r}: give a host and a port in 1 .. 65535, e.g. udp://127.0.0.1:5005")
    try:
        socket.getaddrinfo(host, port, type=socket.SOCK_DGRAM)
    except socket.gaierror as exc:
        raise SosmcError(f"--plant {text!r}: cannot resolve host {host!r} ({exc.strerror})") from None
    return host, port


class UdpLink:
    """A plant behind UDP (:mod:`~sosmc_gym.deploy.protocol`): the plant server or a rig driver."""

    kind = "udp"

    def __init__(self, address: tuple[str, int], context: Context, n_steps: int, log: Log,
                 timeout: float = TIMEOUT) -> None:  # fmt: skip
        self.host, self.port = address
        self.url = f"udp://{self.host}:{self.port}"
        self.context = context
        self.context_id = P.context_id(context)
        self.n_steps = int(n_steps)
        self.log = log
        self.timeout = float(timeout)
        self.k = 0
        self.done = False
        self.started = False
        family, _, _, _, addr = socket.getaddrinfo(self.host, self.port, type=socket.SOCK_DGRAM)[0]
        self.sock = socket.socket(family, socket.SOCK_DGRAM)
        self.sock.connect(addr)  # only this address: datagrams of others are never received, none sent elsewhere
        self._last: P.Message | None = None
        self._t0 = 0.0
        self._t_avail = 0.0

    def _send(self, msg: P.Message) -> None:
        try:
            self.sock.send(P.pack(msg))
        except ConnectionRefusedError:
            raise LinkError(f"no plant listens at {self.url} (connection refused)") from None
        except OSError as exc:
            raise LinkError(f"cannot send to {self.url}: {exc.strerror or exc}") from None

    def _recv(self, until: float) -> P.Message | None:
        """The next message before ``until`` (perf_counter), or None; bad datagrams are skipped."""
        while True:
            left = until - time.perf_counter()
            if left <= 0:
                return None
            self.sock.settimeout(left)
            try:
                data = self.sock.recv(2048)
            except TimeoutError:
                return None
            except ConnectionRefusedError:
                raise LinkError(f"no plant listens at {self.url} (connection refused)") from None
            except OSError as exc:
                raise LinkError(f"cannot receive from {self.url}: {exc.strerror or exc}") from None
            with contextlib.suppress(P.ProtocolError):
                return P.unpack(data)

    def first(self) -> np.ndarray:
        """Start a session (HELLO until measurement 0 comes); measurement 0 as an observation."""
        Ts = self.context.Ts
        hello = P.Message(kind=P.HELLO, seq=self.n_steps, Ts=Ts, context_id=self.context_id)
        give_up = time.perf_counter() + self.timeout
        while True:
            self._send(hello.replace(t_sent=time.perf_counter()))
            msg = self._recv(min(give_up, time.perf_counter() + HELLO_INTERVAL))
            if msg is not None and msg.kind == P.BYE:
                raise LinkError(f"the plant at {self.url} refused the session (its Ts is {msg.Ts} s, ours {Ts} s, "
                                f"or it cannot run {self.n_steps} samples)")  # fmt: skip
            if msg is not None and msg.kind == P.MEASURE and msg.seq == 0:
                break
            if time.perf_counter() >= give_up:
                raise LinkError(f"no measurement from {self.url} within {self.timeout:g} s: is a plant server "
                                "running there?")  # fmt: skip
        if not math.isclose(msg.Ts, Ts, rel_tol=1e-12):
            raise LinkError(f"the plant at {self.url} samples at Ts = {msg.Ts} s, the task at {Ts} s")
        if msg.context_id and msg.context_id != self.context_id:
            raise LinkError(f"the plant at {self.url} serves another task than this run's (context id "
                            f"{msg.context_id:#018x}, ours {self.context_id:#018x}): give both the same --context")
        self.started = True
        self._t0 = self._t_avail = time.perf_counter()
        self._last = msg
        self.done = bool(msg.flags & P.FLAG_END)
        return self.log.sample(0, 0.0, msg.y)

    def exchange(self, u: Any) -> np.ndarray:
        """Send the command of the current sample; the next measurement the plant sends, as an observation."""
        assert self._last is not None
        t_call = time.perf_counter()
        self.log.command(u, t_call - self._t_avail)
        self._send(P.Message(kind=P.COMMAND, seq=self.k, t_sent=t_call, echo_time=self._last.t_sent,
                             u=(float(u[0]), float(u[1]))))  # fmt: skip
        while True:
            msg = self._recv(time.perf_counter() + self.timeout)
            if msg is None:
                raise LinkError(f"the plant at {self.url} fell silent at sample {self.k} (no measurement for "
                                f"{self.timeout:g} s)")  # fmt: skip
            if msg.kind == P.BYE:
                self.done = True
                self.log.ended = "plant stopped"
                raise PlantStopped
            if msg.kind == P.MEASURE and msg.seq > self.k:
                break
        t_recv = time.perf_counter()
        rtt = t_recv - msg.echo_time - msg.echo_hold if msg.echo_seq == self.k and msg.echo_time else math.nan
        self.log.step(msg.u, bool(msg.flags & P.FLAG_HELD), rtt)
        for missing in range(self.k + 1, msg.seq):  # measurements lost on the way: rows of NaN
            self.log.lost += 1
            self.log.sample(missing, math.nan, (math.nan,) * 4)
        self.k = msg.seq
        self._last = msg
        self._t_avail = t_recv
        self.done = bool(msg.flags & P.FLAG_END) or self.k >= self.n_steps
        if msg.flags & P.FLAG_DIVERGED:
            self.log.diverged = True
            self.log.ended = "diverged"
        elif self.done:
            self.log.ended = "horizon"
        return self.log.sample(self.k, t_recv - self._t0, msg.y)

    def close(self) -> None:
        """End the session (BYE) and close the socket."""
        if self.started:
            with contextlib.suppress(LinkError, OSError):
                self._send(P.Message(kind=P.BYE, seq=self.k, t_sent=time.perf_counter()))
        with contextlib.suppress(OSError):
            self.sock.close()


# ---------------------------------------------------------------------------
# the policies: each drives a link (the measurement in, the command out)


class PolicyError(Exception):
    """The policy raised (the original exception is the ``__cause__``)."""

    def __init__(self, k: int, exc: BaseException) -> None:
        super().__init__(f"the policy raised at sample {k}: {type(exc).__name__}: {' '.join(str(exc).split())}")
        self.k = k


class _Shell:
    """What :meth:`ReferenceController.bind_env` reads: the task's ``Ts`` and ``u_max``."""

    def __init__(self, context: Context) -> None:
        self.Ts = context.Ts
        self.u_max = context.u_max


def _feed_env_class() -> type:
    """:class:`~sosmc_gym.envs.env.RTRobotEnv` whose observations come from a link (for a trained agent's
    wrappers, which compute the base command and the agent's observation from them)."""
    from ..envs.env import RTRobotEnv

    class FeedEnv(RTRobotEnv):
        def __init__(self, context: Context, link: Any) -> None:
            super().__init__(context=context)
            self.link = link

        @property
        def t(self) -> float:  # the clock of the wrappers' features: the link's sample
            return float(self.link.k) * self.Ts

        def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None) -> tuple[np.ndarray, dict]:
            super().reset(seed=seed, options=options)
            return self.link.first(), {}

        def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict]:
            a = np.clip(np.asarray(action, dtype=np.float64).reshape(2), -1.0, 1.0)
            obs = self.link.exchange(a * np.asarray(self.u_max, dtype=np.float64))
            return obs, 0.0, False, bool(self.link.done), {}

    return FeedEnv


class LoopPolicy:
    """A policy the runner drives: a reference controller, a trained agent or an export folder.

    Attributes
    ----------
    label : str
        What ``--policy`` named.
    kind : str
        ``"reference"``, ``"agent"`` or ``"export"``.
    record : dict
        The policy's settings, for the log's metadata.
    """

    def __init__(self, label: str, kind: str, obj: Any, record: dict[str, Any]) -> None:
        self.label, self.kind, self.obj, self.record = label, kind, obj, record

    def drive(self, link: Any, context: Context, n_steps: int) -> None:
        """Run the loop until the link is done (or raises)."""
        u_max = np.asarray(context.u_max, dtype=np.float64)
        if self.kind == "agent":
            self._drive_agent(link, context)
            return
        if self.kind == "reference":
            ctrl = self.obj
            ctrl.bind_env(_Shell(context))
            ctrl.follow_context(context)
            ctrl.reset()
            act = ctrl.act
        else:
            pol = self.obj
            pol.reset(period=context.path.period, horizon=n_steps * context.Ts)
            act = pol.act
        obs = link.first()
        while not link.done:
            try:
                a = np.asarray(act(obs), dtype=np.float64).reshape(2)
            except Exception as exc:
                raise PolicyError(link.k, exc) from exc
            obs = link.exchange(np.clip(a, -1.0, 1.0) * u_max)

    def _drive_agent(self, link: Any, context: Context) -> None:
        env = self.obj.wrap_env(_feed_env_class()(context, link))
        try:
            obs, _ = env.reset(seed=0)
        except (LinkError, PlantStopped, KeyboardInterrupt):
            raise
        except Exception as exc:  # the base controller inside the wrapper
            raise PolicyError(link.k, exc) from exc
        start = True
        while not link.done:
            try:
                a, _ = self.obj.predict(obs, episode_start=np.array([start]), deterministic=True)
            except Exception as exc:
                raise PolicyError(link.k, exc) from exc
            start = False
            try:
                obs, _, _, _, _ = env.step(a)
            except (LinkError, PlantStopped, KeyboardInterrupt):
                raise
            except Exception as exc:  # the base controller inside the wrapper
                raise PolicyError(link.k, exc) from exc


def load_policy(spec: str) -> LoopPolicy:
    """``--policy``: a reference controller's name, an export folder, a shipped agent's name or a model file.

    Raises
    ------
    SosmcError
        None of these (the message lists the controllers and the shipped agents).
    """
    from ..controllers import CONTROLLERS, make_controller

    if spec in CONTROLLERS:
        ctrl = make_controller(spec)
        return LoopPolicy(spec, "reference", ctrl, {"controller": spec, **json_ready(ctrl.params())})
    path = Path(spec).expanduser()
    if path.is_dir():
        from . import load

        pol = load(path)
        return LoopPolicy(spec, "export", pol, {"export": str(path), "name": str(getattr(pol, "name", path.name))})
    from ..policies import agents

    if agents.is_shipped_name(spec) and spec not in agents.shipped_agent_names():
        raise SosmcError(f"Unknown policy {spec!r}: not a controller {sorted(CONTROLLERS)}, an export folder, nor a "
                         f"shipped agent {agents.shipped_agent_names()} (a model file is a path ending in .zip)")
    if not agents.is_shipped_name(spec) and not path.is_file():
        raise SosmcError(f"--policy {spec!r}: no such export folder or model file")
    agent = agents.load_agent(spec)
    return LoopPolicy(spec, "agent", agent, {"agent": spec, **json_ready(agent.params())})



# ---------------------------------------------------------------------------
# the report


def _stats_ms(values: np.ndarray) -> dict[str, float | None]:
    v = values[np.isfinite(values)]
    if not len(v):
        return {"p50": None, "p99": None, "max": None}
    return {"p50": float(np.percentile(v, 50)) * 1e3, "p99": float(np.percentile(v, 99)) * 1e3,
            "max": float(np.max(v)) * 1e3}  # fmt: skip


@dataclass
class Report:
    """The latency report and the outcome of one run (``summary.json``; times in ms)."""

    status: str  #: "completed", "interrupted", "plant silent", "policy error", "plant stopped", "diverged"
    plant: str
    policy: str
    Ts: float
    steps: int  #: commands sent (steps the loop closed)
    missed: int  #: steps run on a held command (missed deadlines)
    lost: int  #: measurements that never arrived (udp)
    compute_ms: dict[str, float | None] = field(default_factory=dict)
    loop_delay_ms: dict[str, float | None] = field(default_factory=dict)
    rtt_ms: dict[str, float | None] = field(default_factory=dict)
    jitter_ms: dict[str, float | None] = field(default_factory=dict)
    lateness_ms: dict[str, float | None] = field(default_factory=dict)
    rms_r: float | None = None
    rms_phi: float | None = None
    error: str = ""
    out: str = ""

    @classmethod
    def of(cls, log: Log, status: str, plant: str, policy: str, error: str = "") -> Report:
        cols = log.columns()
        Ts = log.context.Ts
        sent = np.isfinite(cols["u_r"]) if len(log.rows) else np.zeros(0, dtype=bool)
        held = cols["held"][np.isfinite(cols["held"])] if len(log.rows) else np.zeros(0)
        period = cols["period"] if len(log.rows) else np.zeros(0)
        rep = cls(status=status, plant=plant, policy=policy, Ts=Ts, steps=int(sent.sum()), missed=int(held.sum()),
                  lost=log.lost, error=error)  # fmt: skip
        if len(log.rows):
            rep.compute_ms = _stats_ms(cols["compute"])
            rep.loop_delay_ms = _stats_ms(cols["loop_delay"])
            rep.rtt_ms = _stats_ms(cols["rtt"])
            dev = np.abs(period - Ts)
            dev = dev[np.isfinite(dev)]
            rep.jitter_ms = {"std": float(np.std(period[np.isfinite(period)])) * 1e3 if len(dev) else None,
                             "p99": float(np.percentile(dev, 99)) * 1e3 if len(dev) else None,
                             "max": float(np.max(dev)) * 1e3 if len(dev) else None}  # fmt: skip
            rep.lateness_ms = _stats_ms(cols["lateness"])
        rep.rms_r, rep.rms_phi = measured_rms(log)
        return rep

    def as_dict(self) -> dict[str, Any]:
        """JSON-ready."""
        return json_ready(dict(self.__dict__))

    def lines(self) -> list[str]:
        """The report as printed (the last line: ``compute p99 X ms, missed deadlines N of M``)."""
        def f(d: dict[str, Any], key: str) -> str:
            v = d.get(key)
            return "-" if v is None else f"{v:.3f}"

        c, j, d, r = self.compute_ms, self.jitter_ms, self.loop_delay_ms, self.rtt_ms
        out = [f"{self.policy} on {self.plant}: {self.status}{': ' + self.error if self.error else ''}",
               f"steps {self.steps} at Ts = {self.Ts * 1e3:g} ms, lost measurements {self.lost}",
               f"compute latency [ms]: p50 {f(c, 'p50')}, p99 {f(c, 'p99')}, max {f(c, 'max')}",
               f"period jitter [ms]: std {f(j, 'std')}, p99 |dT| {f(j, 'p99')}, max |dT| {f(j, 'max')}",
               f"loop delay [ms]: p50 {f(d, 'p50')}, p99 {f(d, 'p99')}, max {f(d, 'max')}"]  # fmt: skip
        if r.get("p50") is not None:
            out.append(f"command round trip [ms]: p50 {f(r, 'p50')}, p99 {f(r, 'p99')}, max {f(r, 'max')}")
        if self.rms_r is not None and self.rms_phi is not None:
            out.append(f"rms_r = {self.rms_r:.4e} m, rms_phi = {self.rms_phi:.4e} m (measured, last revolution)")
        out.append(f"compute p99 {f(c, 'p99')} ms, missed deadlines {self.missed} of {self.steps}")
        return out


def measured_rms(log: Log) -> tuple[float | None, float | None]:
    """The metric (SPEC section 5: RMS over the last revolution) of the measured errors, if the run reached its
    horizon without diverging; else ``(None, None)``. With an ideal sensor the measured errors are the true ones."""
    from ..sim.metrics import metric_window, window_rms

    if log.diverged or len(log.rows) != log.n_steps + 1:
        return None, None
    cols = log.columns()
    err = np.stack([cols["e_r"], cols["e_phi"]], axis=1)
    k0, k1 = metric_window(log.n_steps, log.context.window_steps)
    if not np.all(np.isfinite(err[k0:k1])):
        return None, None
    rms_r, rms_phi = window_rms(err, k0, k1)
    return float(rms_r), float(rms_phi)


# ---------------------------------------------------------------------------
# writing


def encode_log(log: Log, meta: dict[str, Any], suffix: str) -> bytes:
    """The log as ``.mat`` (scipy.io.savemat), ``.npz`` or ``.csv`` (``# key: JSON`` lines, then the columns)."""
    cols = log.columns()
    units = {name: unit for name, (unit, _) in LOG_COLUMNS.items()}
    meta = {**meta, "units": units, "log_version": LOG_VERSION}
    if suffix == ".mat":
        import scipy.io

        data: dict[str, Any] = {name: np.asarray(a, dtype=np.float64).reshape(-1, 1) for name, a in cols.items()}
        data["columns"] = np.array(list(cols), dtype=object)
        for key, value in meta.items():
            data[f"{key}_json"] = json.dumps(value)
        buf = io.BytesIO()
        scipy.io.savemat(buf, data, do_compression=True, oned_as="column")
        return buf.getvalue()
    if suffix == ".npz":
        arrays: dict[str, Any] = dict(cols)
        arrays["columns"] = np.array(list(cols))
        for key, value in meta.items():
            arrays[f"{key}_json"] = np.array(json.dumps(value))
        buf = io.BytesIO()
        np.savez_compressed(buf, **arrays)
        return buf.getvalue()
    if suffix == ".csv":
        text = io.StringIO()
        for key, value in meta.items():
            text.write(f"# {key}: {json.dumps(value)}\n")
        w = csv.writer(text, lineterminator="\n")
        w.writerow(list(cols))
        for i in range(len(log.rows)):
            w.writerow([str(int(cols[n][i])) if n == "k" else _cell(float(cols[n][i])) for n in cols])
        return text.getvalue().encode("utf-8")
    raise SosmcError(f"unknown log format {suffix!r}; one of .mat, .npz, .csv")


def _cell(v: float) -> str:
    """A CSV cell: ``repr`` (reads back bit for bit) or ``NaN``."""
    return "NaN" if math.isnan(v) else repr(v)


#: The log files of a run, in the order written.
LOG_FILES = ("log.csv", "log.npz", "log.mat")


def plot_log(log: Log, title: str) -> bytes | None:
    """The diagnostic plot of the run (:func:`~sosmc_gym.bench.plotting.plot_episode`) as PNG bytes; None
    without matplotlib or with fewer than 2 samples."""
    if len(log.rows) < 2:
        return None
    try:
        from ..bench.plotting import plot_episode
    except ModuleNotFoundError:  # pragma: no cover - the plots extra
        return None
    from ..sim.metrics import TrackingResult, metric_window

    cols = log.columns()
    n = len(log.rows)

    def two(a: str, b: str, rows: int = n) -> np.ndarray:
        return np.stack([cols[a][:rows], cols[b][:rows]], axis=1)

    rms_r, rms_phi = measured_rms(log)
    series = {"t": cols["t"], "q": two("r", "phi"), "q_dot": two("r_dot", "phi_dot"), "q_d": two("r_d", "phi_d"),
              "q_dot_d": two("r_dot_d", "phi_dot_d"), "f": two("f_r", "f_phi"),
              "u": two("u_applied_r", "u_applied_phi", n - 1), "err": two("e_r", "e_phi")}  # fmt: skip
    res = TrackingResult(rms_r=rms_r, rms_phi=rms_phi, diverged=log.diverged,
                         divergence_time=(n - 1) * log.context.Ts if log.diverged else None,
                         reason="diverged" if log.diverged else "", series=series)  # fmt: skip
    window = metric_window(log.n_steps, log.context.window_steps)
    try:
        fig = plot_episode(res, title=title, window=window)
    except ModuleNotFoundError:  # pragma: no cover - the plots extra
        return None
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=90)
    return buf.getvalue()


# ---------------------------------------------------------------------------
# the run


def run_experiment(
    policy: str | LoopPolicy,
    plant: str,
    duration: float,
    out: str | Path,
    *,
    context: Context | None = None,
    timeout: float = TIMEOUT,
    force: bool = False,
    realtime: bool = True,
    rt_priority: int | None = None,
    announce: Callable[[str], None] | None = None,
) -> Report:
    """Run ``policy`` against ``plant`` for ``duration`` seconds and write the log into ``out``.

    Parameters
    ----------
    policy : str or LoopPolicy
        :func:`load_policy`'s ``--policy``.
    plant : str
        ``"sim"`` or ``"udp://HOST:PORT"`` (:func:`parse_plant`).
    duration : float
        Length of the run [s]: ``round(duration / Ts)`` steps (at least 1).
    out : str or Path
        The log directory, claimed exclusively (:func:`sosmc_gym.files.claim_dir`; ``force``: over a previous
        result).
    context : Context, optional
        The task (default: the nominal benchmark); its horizon becomes the run's. A udp plant must serve the
        same task (checked by the context id, when the plant sends one).
    timeout : float
        Time without a measurement after which a udp plant is silent [s].
    realtime : bool
        ``False`` (sim only): no clock, every command on time (a deterministic check of the loop).
    rt_priority : int, optional
        Run the loop (not the loading, the warm-up or the writing) under ``SCHED_FIFO`` at this priority
        (:func:`~sosmc_gym.deploy.plant_server.set_rt_priority`; root or ``CAP_SYS_NICE``).
    announce : callable, optional
        Receives progress lines.

    Returns
    -------
    Report
        ``status`` says how the run ended: ``"completed"``, ``"interrupted"`` (KeyboardInterrupt),
        ``"plant silent"``/``"plant stopped"``, ``"policy error"``, ``"diverged"``. The log is complete in
        every case. A KeyboardInterrupt is not re-raised: the report says it.

    Raises
    ------
    SosmcError
        Bad arguments (before anything is claimed or sent).
    """
    from ..files import claim_dir
    from ..provenance import git_commit, package_version

    ctx = Context() if context is None else context
    if not isinstance(ctx, Context):
        raise SosmcError(f"context must be a Context, got {type(ctx).__name__}")
    if isinstance(duration, bool) or not isinstance(duration, (int, float)) or not math.isfinite(duration) \
            or duration <= 0:  # fmt: skip
        raise SosmcError(f"duration must be a number of seconds > 0, got {duration!r}")
    n_steps = max(1, round(duration / ctx.Ts))
    run_ctx = with_horizon(ctx, n_steps)
    address = parse_plant(plant)
    pol = policy if isinstance(policy, LoopPolicy) else load_policy(policy)
    say = announce or (lambda _m: None)
    if realtime:
        warm_up(pol, ctx)
    claim = claim_dir(out, force=force)
    log = Log(run_ctx, n_steps)
    status, error = "completed", ""
    link: Any = None
    try:
        if address is None:
            link = SimLink(run_ctx, n_steps, log, realtime=realtime)
        else:
            link = UdpLink(address, run_ctx, n_steps, log, timeout=timeout)
        say(f"running {pol.label} on {plant} for {n_steps} steps ({n_steps * ctx.Ts:g} s)")
        try:
            with realtime_scheduling(rt_priority if realtime else None):
                pol.drive(link, run_ctx, n_steps)
            if log.diverged:
                status = "diverged"
        except PlantStopped:
            status = "plant stopped"
        except KeyboardInterrupt:
            status = "interrupted"
        except LinkError as exc:
            status, error = "plant silent", str(exc)
        except PolicyError as exc:
            status, error = "policy error", str(exc)
        finally:
            with contextlib.suppress(KeyboardInterrupt):
                link.close()
        report = Report.of(log, status, plant, pol.label, error)
        report.out = str(claim.path)
        meta = {"context": run_ctx.to_dict(), "policy": pol.record, "plant": plant, "summary": report.as_dict(),
                "provenance": {"sosmc_gym": package_version(), "git": git_commit(),
                               "created_utc": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime())}}  # fmt: skip
        with _deferred_interrupts():  # a second Ctrl-C does not cut the log short
            for name in LOG_FILES:
                claim.write(name, encode_log(log, meta, Path(name).suffix))
            png = plot_log(log, f"{pol.label} on {plant}")
            if png is not None:
                claim.write("episode.png", png)
            claim.write("summary.json", json.dumps(meta["summary"], indent=1) + "\n")
            claim.complete()
    finally:
        claim.release()
    return report


#: Samples of the warm-up run before the clock starts (numba compiles the kernels on their first call).
WARM_UP_STEPS = 5


def warm_up(policy: LoopPolicy, context: Context) -> None:
    """Run ``policy`` a few samples against the simulator without a clock, so that the first real samples do
    not pay for compiling the kernels (the policy is reset again by the run). A policy that raises here raises
    again in the run, which reports it."""
    try:
        ctx = with_horizon(context, WARM_UP_STEPS)
        policy.drive(SimLink(ctx, WARM_UP_STEPS, Log(ctx, WARM_UP_STEPS), realtime=False), ctx, WARM_UP_STEPS)
    except (SosmcError, PolicyError):
        pass


@contextlib.contextmanager
def _deferred_interrupts() -> Any:
    """Hold SIGINT while the log is written (re-raised after), in the main thread."""
    import signal
    import threading

    if threading.current_thread() is not threading.main_thread():
        yield
        return
    got: list[int] = []
    old = signal.signal(signal.SIGINT, lambda signum, frame: got.append(signum))
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, old)
    if got:
        raise KeyboardInterrupt


__all__ = [
    "HELLO_INTERVAL",
    "LOG_COLUMNS",
    "LOG_FILES",
    "LOG_VERSION",
    "TIMEOUT",
    "WARM_UP_STEPS",
    "LinkError",
    "Log",
    "LoopPolicy",
    "PlantStopped",
    "PolicyError",
    "Report",
    "SimLink",
    "UdpLink",
    "encode_log",
    "load_policy",
    "measured_rms",
    "parse_plant",
    "plot_log",
    "run_experiment",
    "warm_up",
]
