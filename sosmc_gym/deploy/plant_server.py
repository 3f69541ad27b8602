"""The plant server: the benchmark's simulator in real time over UDP (``sosmc-gym plant-server``).

It stands in for a real RT-robot. :class:`PlantCore` is the plant itself, stepped by command: an
:class:`~sosmc_gym.envs.env.RTRobotEnv` of the task (the benchmark's own physics, integrator and actuator
limit), with the zero-order hold of a real amplifier: a step without its command runs on the command applied
over the step before (counted). :class:`PlantServer` puts it on the wall clock: one session per runner (a
``HELLO``), the sample ``k`` sent at ``t0 + k Ts`` (absolute :func:`time.perf_counter` deadlines, so the
period does not drift), the command of sample ``k`` applied over ``[t_k, t_{k+1}]`` if it arrives before
``t_{k+1}``, else held (ZOH, counted) and dropped when it comes (counted late). The wire format is
:mod:`sosmc_gym.deploy.protocol`; docs/experiments.md says what a rig driver must do to take its place.

The server answers only the address a session's ``HELLO`` came from and binds ``127.0.0.1`` unless told
otherwise.
"""

from __future__ import annotations

import contextlib
import math
import select
import socket
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ..errors import SosmcError
from ..sim.context import Context
from . import protocol as P

#: Default time a session waits for its runner before it ends (no datagram at all) [s].
IDLE_TIMEOUT = 1.0
#: The last part of every wait is a busy wait on the clock (``time.sleep`` wakes up late by up to ~0.1 ms) [s].
SPIN = 2e-4
#: A measurement sent later than this after its deadline counts as an overrun of the server itself [s].
OVERRUN = 1e-3


#: Largest ``--rt-priority`` (Linux SCHED_FIFO priorities are 1 .. 99).
MAX_RT_PRIORITY = 99


def set_rt_priority(priority: int) -> str:
    """Run this process under the real-time scheduler (Linux ``SCHED_FIFO`` at ``priority``), as a rig's control
    loop does, so that other processes do not delay its samples; returns what was set.

    It needs root or ``CAP_SYS_NICE``. The loops here sleep between samples (a busy wait of :data:`SPIN` at most),
    so they leave the CPU to other processes.

    Raises
    ------
    SosmcError
        Not Linux, a priority outside 1 .. 99, or not permitted.
    """
    import os

    if isinstance(priority, bool) or not isinstance(priority, int) or not 1 <= priority <= MAX_RT_PRIORITY:
        raise SosmcError(f"the real-time priority must be an integer in 1 .. {MAX_RT_PRIORITY}, got {priority!r}")
    if not hasattr(os, "sched_setscheduler"):
        raise SosmcError("a real-time priority needs Linux (os.sched_setscheduler)")
    try:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))
    except PermissionError:
        raise SosmcError(f"SCHED_FIFO priority {priority} is not permitted (it needs root or CAP_SYS_NICE); run "
                         "without --rt-priority") from None  # fmt: skip
    except OSError as exc:
        raise SosmcError(f"cannot set SCHED_FIFO priority {priority}: {exc.strerror or exc}") from None
    return f"SCHED_FIFO priority {priority}"


@contextlib.contextmanager
def realtime_scheduling(priority: int | None) -> Any:
    """:func:`set_rt_priority` for the ``with`` block (nothing if ``priority`` is None); the scheduler before it
    afterwards."""
    if priority is None:
        yield ""
        return
    import os

    policy, param = os.sched_getscheduler(0), os.sched_getparam(0)
    text = set_rt_priority(priority)
    try:
        yield text
    finally:
        with contextlib.suppress(OSError):
            os.sched_setscheduler(0, policy, param)


def with_horizon(context: Context, n_steps: int) -> Context:
    """``context`` with an episode of ``n_steps`` samples (its ``n_revolutions`` changed; everything else kept).

    Raises
    ------
    SosmcError
        ``n_steps`` is not an integer >= 1, or more than an episode may have (``10**6`` samples).
    """
    if isinstance(n_steps, bool) or not isinstance(n_steps, int) or n_steps < 1:
        raise SosmcError(f"an episode has an integer number of samples >= 1, got {n_steps!r}")
    if n_steps == context.n_steps:
        return context
    k = round(context.path.period / context.Ts)
    whole = abs(k * context.Ts - context.path.period) <= 1e-9 * context.path.period
    n_rev = n_steps / k if whole else n_steps * context.Ts / context.path.period
    return context.replace(n_revolutions=n_rev)


def ideal_sensor(context: Context) -> bool:
    """True if the task's measurement is the state itself (no noise, no quantization, no delay)."""
    return not any(context.noise_std) and not any(context.quantization) and context.delay == 0


class PlantCore:
    """The simulated plant stepped by command, with a zero-order hold (no clock: deterministic).

    Parameters
    ----------
    context : Context
        The task (plant, motors, friction, disturbance, sensor, delay, path); its horizon is set by
        :meth:`start`.
    rigid : bool
        Simulate without motor dynamics.
    seed : int
        Seed of the measurement noise (``env.reset(seed=...)``).

    Notes
    -----
    The measurement ``y`` of a sample is the env's (SPEC section 7): with an ideal sensor
    (:func:`ideal_sensor`) the state itself in float64, else the observation's ``r, phi, r_dot, phi_dot``
    (noisy, quantized, delayed as the task says; float32 precision).
    """

    def __init__(self, context: Context | None = None, rigid: bool = False, seed: int = 0) -> None:
        from ..envs.env import RTRobotEnv

        self.context = Context() if context is None else context
        if not isinstance(self.context, Context):
            raise SosmcError(f"context must be a Context, got {type(self.context).__name__}")
        self.rigid = bool(rigid)
        self.seed = seed
        self._ideal = ideal_sensor(self.context)
        self._make_env = lambda ctx: RTRobotEnv(context=ctx, rigid=self.rigid)
        self.env: Any = None
        self.k = 0
        self.applied = np.zeros(2)  #: the command applied over the last step [N, N m] (the ZOH's value)
        self.n_held = 0  #: steps of this episode run on the held command
        self.done = False
        self.diverged = False

    @property
    def Ts(self) -> float:
        """Sample time [s]."""
        return float(self.context.Ts)

    @property
    def u_max(self) -> np.ndarray:
        """Actuator limit [N, N m]."""
        return np.asarray(self.context.u_max, dtype=np.float64)

    def start(self, n_steps: int = 0) -> tuple[float, float, float, float]:
        """Reset the plant for an episode of ``n_steps`` samples (0: the task's own) and return measurement 0."""
        ctx = self.context if not n_steps else with_horizon(self.context, n_steps)
        if self.env is None or self.env.context != ctx:
            self.env = self._make_env(ctx)
        self.n_steps = int(self.env.n_steps)
        obs, _ = self.env.reset(seed=self.seed)
        self.k = 0
        self.applied = np.zeros(2)
        self.n_held = 0
        self.done = bool(self.env.status != 0)
        self.diverged = self.done
        return self._measure(obs)

    def _measure(self, obs: np.ndarray) -> tuple[float, float, float, float]:
        src = self.env.state[:4] if self._ideal else np.asarray(obs[:4], dtype=np.float64)
        return (float(src[0]), float(src[1]), float(src[2]), float(src[3]))

    def step(self, u: Any = None) -> tuple[tuple[float, float, float, float], int]:
        """Integrate one sample with command ``u`` [N, N m], or with the held one if ``u`` is None.

        A command that is not 2 finite numbers is held too (as missing). Returns the next sample's
        measurement and its :mod:`~sosmc_gym.deploy.protocol` flags (``FLAG_HELD``, ``FLAG_END``,
        ``FLAG_DIVERGED``).

        Raises
        ------
        SosmcError
            The episode has ended (call :meth:`start`).
        """
        if self.env is None or self.done:
            raise SosmcError("the plant's episode has ended (or not started): call start()")
        flags = 0
        cmd = None if u is None else np.asarray(u, dtype=np.float64).reshape(-1)
        if cmd is None or cmd.shape != (2,) or not np.all(np.isfinite(cmd)):
            cmd = self.applied  # zero-order hold
            flags |= P.FLAG_HELD
            self.n_held += 1
        obs, _, terminated, truncated, info = self.env.step(cmd / self.u_max)
        self.applied = np.asarray(info["u"], dtype=np.float64).copy()  # after the actuator limit
        self.k += 1
        if terminated:
            self.diverged = True
            flags |= P.FLAG_DIVERGED
        if terminated or truncated:
            self.done = True
            flags |= P.FLAG_END
        return self._measure(obs), flags

    def result(self) -> Any:
        """The episode so far (true states): :meth:`RTRobotEnv.result`."""
        return self.env.result()


@dataclass
class Counters:
    """What a server did (printed when it stops)."""

    sessions: int = 0  #: sessions started (a HELLO)
    steps: int = 0  #: plant steps
    held: int = 0  #: steps run on the held command (ZOH): the command missing or late
    late: int = 0  #: commands that came after their step (dropped)
    early: int = 0  #: commands for a sample not yet sent (dropped)
    duplicate: int = 0  #: a second command for a sample (dropped)
    bad: int = 0  #: datagrams that are no message of this protocol version (dropped)
    foreign: int = 0  #: datagrams from another address than the session's (dropped)
    overruns: int = 0  #: measurements the server itself sent more than OVERRUN after their deadline
    max_lateness: float = 0.0  #: the latest measurement after its deadline [s]
    ended: dict[str, int] = field(default_factory=dict)  #: sessions by how they ended

    def line(self) -> str:
        """The counters as one line."""
        ends = ", ".join(f"{v} {k}" for k, v in sorted(self.ended.items())) or "none"
        return (f"{self.sessions} sessions ({ends}), {self.steps} steps, {self.held} held (ZOH), {self.late} late, "
                f"{self.early} early and {self.duplicate} duplicate commands dropped, {self.bad} bad and "
                f"{self.foreign} foreign datagrams, {self.overruns} overruns (max {self.max_lateness * 1e3:.3f} ms "
                "late)")  # fmt: skip

    def as_dict(self) -> dict[str, Any]:
        """JSON-ready."""
        return {k: (dict(v) if isinstance(v, dict) else v) for k, v in self.__dict__.items()}


class PlantServer:
    """:class:`PlantCore` on the wall clock behind a UDP socket (see the module docstring).

    Parameters
    ----------
    context : Context, optional
        The task (default: the nominal benchmark).
    host : str
        Address to bind (default loopback).
    port : int
        UDP port (0: a free one, see :attr:`address`).
    idle_timeout : float
        A session ends when its runner sends nothing for this long [s].
    rigid : bool
        Simulate without motor dynamics.
    """

    def __init__(self, context: Context | None = None, host: str = "127.0.0.1", port: int = 0,
                 idle_timeout: float = IDLE_TIMEOUT, rigid: bool = False) -> None:  # fmt: skip
        self.core = PlantCore(context, rigid=rigid)
        self.context_id = P.context_id(self.core.context)
        self.idle_timeout = float(idle_timeout)
        self.counters = Counters()
        try:
            infos = socket.getaddrinfo(host, port, type=socket.SOCK_DGRAM)
        except socket.gaierror as exc:
            raise SosmcError(f"--host {host!r}: not an address of this machine ({exc.strerror})") from None
        family, _, _, _, addr = infos[0]
        self.sock = socket.socket(family, socket.SOCK_DGRAM)
        try:
            self.sock.bind(addr)
        except OSError as exc:
            self.sock.close()
            raise SosmcError(f"cannot listen on udp://{host}:{port}: {exc.strerror or exc}") from None
        self.sock.setblocking(False)
        self.address = self.sock.getsockname()[:2]
        with contextlib.suppress(SosmcError):  # e.g. a delay longer than the warm-up's horizon: no warm-up
            self.core.start(self.core.context.delay + 2)  # the kernels compile (or load) now, not in a session
            self.core.step(np.zeros(2))

    def close(self) -> None:
        """Close the socket (idempotent)."""
        with contextlib.suppress(OSError):
            self.sock.close()

    def __enter__(self) -> PlantServer:
        return self

    def __exit__(self, *exc: Any) -> None:
        self.close()

    # -- datagrams -----------------------------------------------------
    def _recv(self) -> list[tuple[P.Message, Any, float]]:
        """Every datagram waiting: (message, sender, receive time); bad ones counted and dropped."""
        out = []
        while True:
            try:
                data, addr = self.sock.recvfrom(2048)
            except (BlockingIOError, InterruptedError):
                return out
            except OSError:  # e.g. ICMP port unreachable of an earlier send to a runner that is gone
                return out
            now = time.perf_counter()
            try:
                out.append((P.unpack(data), addr, now))
            except P.ProtocolError:
                self.counters.bad += 1

    def _send(self, msg: P.Message, addr: Any) -> None:
        with contextlib.suppress(OSError):  # a runner that is gone: the session ends by its idle timeout
            self.sock.sendto(P.pack(msg), addr)

    def _wait(self, until: float, stop: Callable[[], bool]) -> bool:
        """Wait until ``until`` or a datagram (select, then a busy wait for the last :data:`SPIN`); True if one
        may be there."""
        while not stop():
            left = until - time.perf_counter()
            if left <= 0:
                return False
            timeout = min(left - SPIN, 0.05) if left > SPIN else 0.0
            readable, _, _ = select.select([self.sock], [], [], max(timeout, 0.0))
            if readable:
                return True
        return False

    # -- serving -------------------------------------------------------
    def serve(self, duration: float | None = None, stop: Callable[[], bool] | None = None,
              max_sessions: int | None = None, announce: Callable[[str], None] | None = None) -> Counters:
        """Serve sessions until ``duration`` [s] has passed, ``stop()`` is True or ``max_sessions`` ended.

        Returns the :class:`Counters` (also :attr:`counters`).
        """
        end = math.inf if duration is None else time.perf_counter() + float(duration)
        user_stop = stop or (lambda: False)

        def stopping() -> bool:
            return user_stop() or time.perf_counter() >= end

        while not stopping():
            if max_sessions is not None and self.counters.sessions >= max_sessions:
                break
            if not self._wait(min(end, time.perf_counter() + 0.1), stopping):
                continue
            for msg, addr, _ in self._recv():
                if msg.kind == P.HELLO:
                    how = self._session(msg, addr, stopping, announce)
                    self.counters.ended[how] = self.counters.ended.get(how, 0) + 1
                    break
        return self.counters

    def _session(self, hello: P.Message, client: Any, stopping: Callable[[], bool],
                 announce: Callable[[str], None] | None) -> str:  # fmt: skip
        """Run one session for ``client``; returns how it ended."""
        c, core = self.counters, self.core
        c.sessions += 1
        if hello.Ts and not math.isclose(hello.Ts, core.Ts, rel_tol=1e-12):
            self._send(P.Message(kind=P.BYE, Ts=core.Ts, context_id=self.context_id, t_sent=time.perf_counter()),
                       client)  # fmt: skip
            return "refused (Ts)"
        try:
            y = core.start(int(hello.seq))
        except SosmcError:
            self._send(P.Message(kind=P.BYE, Ts=core.Ts, context_id=self.context_id, t_sent=time.perf_counter()),
                       client)  # fmt: skip
            return "refused (horizon)"
        if announce is not None:
            announce(f"session {c.sessions}: {client[0]}:{client[1]}, {core.n_steps} samples")
        Ts, k = core.Ts, 0
        base = P.Message(kind=P.MEASURE, Ts=Ts, context_id=self.context_id)
        t0 = time.perf_counter()
        first = base.replace(seq=0, y=y, t_sent=t0, flags=P.FLAG_END if core.done else 0)
        self._send(first, client)
        last_heard = t0
        echo: tuple[int, float, float] | None = None  # (seq, client t_sent, our receive time)
        while not core.done:
            stepped: tuple[Any, int] | None = None  # the step, integrated as soon as its command came
            deadline = t0 + (k + 1) * Ts
            while True:
                if stopping():
                    self._send(base.replace(kind=P.BYE, seq=k, t_sent=time.perf_counter()), client)
                    return "stopped"
                if time.perf_counter() - last_heard > self.idle_timeout:
                    return "idle"
                if not self._wait(deadline, stopping):
                    if time.perf_counter() >= deadline:
                        break
                    continue
                for msg, addr, t_recv in self._recv():
                    if addr != client:
                        c.foreign += 1
                        continue
                    last_heard = t_recv
                    if msg.kind == P.BYE:
                        return "bye"
                    if msg.kind == P.HELLO:
                        if k == 0:
                            self._send(first, client)  # measurement 0 was lost: send it again
                        continue
                    if msg.kind != P.COMMAND:
                        c.bad += 1
                        continue
                    if msg.seq < k:
                        c.late += 1
                    elif msg.seq > k:
                        c.early += 1
                    elif stepped is not None:
                        c.duplicate += 1
                    else:
                        stepped = core.step(msg.u)  # sent at the deadline, not before
                        echo = (msg.seq, msg.t_sent, t_recv)
            y, flags = core.step(None) if stepped is None else stepped
            c.steps += 1
            if flags & P.FLAG_HELD:
                c.held += 1
            k += 1
            now = time.perf_counter()
            lateness = now - deadline
            c.max_lateness = max(c.max_lateness, lateness)
            if lateness > OVERRUN:
                c.overruns += 1
            e_seq, e_time, e_hold = (0, 0.0, 0.0) if echo is None else (echo[0], echo[1], now - echo[2])
            self._send(base.replace(seq=k, flags=flags, t_sent=now, y=y, u=tuple(core.applied), echo_seq=e_seq,
                                    echo_time=e_time, echo_hold=e_hold, n_held=core.n_held), client)  # fmt: skip
        return "diverged" if core.diverged else "horizon"


__all__ = ["IDLE_TIMEOUT", "MAX_RT_PRIORITY", "OVERRUN", "SPIN", "Counters", "PlantCore", "PlantServer", "ideal_sensor",
           "realtime_scheduling", "set_rt_priority", "with_horizon"]
