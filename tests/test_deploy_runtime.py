"""The plant server, its wire format and the experiment runner (issue 34).

No test here bounds a time: the real-time runs only check that the loop ran and logged; the timing numbers
come from benchmarks/experiment_latency.py. Every subprocess (plant server, runner) is ended in a ``finally``.
"""

from __future__ import annotations

import dataclasses
import json
import os
import shutil
import signal
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest

from sosmc_gym import evaluate, make_controller
from sosmc_gym.deploy import protocol as P
from sosmc_gym.deploy.plant_server import PlantCore, PlantServer, with_horizon
from sosmc_gym.deploy.runner import (
    LOG_COLUMNS,
    LOG_FILES,
    LoopPolicy,
    parse_plant,
    run_experiment,
)
from sosmc_gym.envs.env import RTRobotEnv
from sosmc_gym.errors import SosmcError
from sosmc_gym.sim.context import Context

ENV = {**os.environ, "MPLBACKEND": "Agg", "COLUMNS": "120"}


def cli_cmd(*args: str) -> list[str]:
    exe = shutil.which("sosmc-gym")
    return [*([exe] if exe else [sys.executable, "-m", "sosmc_gym.cli"]), *args]


def die_with_parent() -> None:  # pragma: no cover - runs in the child
    """A subprocess of these tests ends when the test process does (Linux: PR_SET_PDEATHSIG = SIGKILL)."""
    import contextlib
    import ctypes
    import ctypes.util

    with contextlib.suppress(OSError, AttributeError):
        ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6").prctl(1, int(signal.SIGKILL), 0, 0, 0)


def cli(*args: str, timeout: float = 300) -> subprocess.CompletedProcess[str]:
    return subprocess.run(cli_cmd(*args), capture_output=True, text=True, env=ENV, timeout=timeout, check=False)


def free_udp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def read_log(out: Path) -> dict[str, np.ndarray]:
    with np.load(out / "log.npz") as d:
        return {k: d[k] for k in d.files}


def check_log(out: Path) -> tuple[dict[str, np.ndarray], dict]:
    """Every log file is there, the npz has every column, and the CSV's header row names them."""
    for name in (*LOG_FILES, "summary.json"):
        assert (out / name).is_file(), name
    assert not (out / ".incomplete").exists()
    cols = read_log(out)
    for name in LOG_COLUMNS:
        assert name in cols, name
    header = next(ln for ln in (out / "log.csv").read_text().splitlines() if not ln.startswith("#"))
    assert header.split(",") == list(LOG_COLUMNS)
    import scipy.io

    mat = scipy.io.loadmat(out / "log.mat")
    assert mat["k"].shape == (len(cols["k"]), 1)
    return cols, json.loads((out / "summary.json").read_text())


# -- the wire format ---------------------------------------------------------
def test_protocol_round_trip_every_kind():
    msgs = [P.Message(kind=P.HELLO, seq=6000, Ts=0.01, context_id=2**64 - 1, t_sent=12.5),
            P.Message(kind=P.MEASURE, seq=17, flags=P.FLAG_HELD | P.FLAG_END, t_sent=1.25, echo_time=1.0,
                      echo_hold=3e-4, echo_seq=16, n_held=3, u=(12.5, -3.25), y=(0.75, 0.1, -0.2, 3.14), Ts=0.01,
                      context_id=7),
            P.Message(kind=P.COMMAND, seq=2**32 - 1, u=(-250.0, 1000.0), t_sent=9.0, echo_time=8.5),
            P.Message(kind=P.BYE, seq=3)]  # fmt: skip
    for m in msgs:
        data = P.pack(m)
        assert len(data) == P.SIZE == 112
        assert data[:4] == P.MAGIC
        assert P.unpack(data) == m
    # the layout is little-endian at the documented offsets
    data = P.pack(msgs[1])
    assert int.from_bytes(data[8:12], "little") == 17  # seq
    assert np.frombuffer(data[64:96], "<f8").tolist() == [0.75, 0.1, -0.2, 3.14]  # y
    assert [f[0] for f in P.FIELDS][2:] == [f.name for f in dataclasses.fields(P.Message)]  # the documented table


def test_protocol_refuses_other_datagrams():
    good = P.pack(P.Message(kind=P.COMMAND, seq=1))
    with pytest.raises(P.ProtocolError, match="bad magic"):
        P.unpack(b"XXXX" + good[4:])
    with pytest.raises(P.ProtocolError, match="version 2"):
        P.unpack(good[:4] + (2).to_bytes(2, "little") + good[6:])
    with pytest.raises(P.ProtocolError, match="112 bytes, got 111"):
        P.unpack(good[:-1])
    with pytest.raises(P.ProtocolError, match="kind 9"):
        P.unpack(good[:6] + (9).to_bytes(2, "little") + good[8:])
    with pytest.raises(P.ProtocolError, match="seq"):
        P.pack(P.Message(kind=P.COMMAND, seq=-1))
    with pytest.raises(P.ProtocolError, match="seq"):
        P.pack(P.Message(kind=P.COMMAND, seq=2**32))
    with pytest.raises(P.ProtocolError, match="unknown message kind"):
        P.pack(P.Message(kind=0))


def test_context_id_tells_tasks_apart():
    assert P.context_id(Context()) == P.context_id(Context())
    assert P.context_id(Context()) != P.context_id(Context.from_alpha(2.0))
    assert P.context_id(Context()) != 0


# -- the plant: zero-order hold, deterministic ---------------------------------
def test_zoh_holds_the_last_command_and_counts():
    core = PlantCore(Context())
    core.start(10)
    u = np.array([20.0, -5.0])
    y1, f1 = core.step(u)
    assert f1 == 0
    held = [core.step(None) for _ in range(3)]
    assert all(flags & P.FLAG_HELD for _, flags in held)
    assert core.n_held == 3
    np.testing.assert_array_equal(core.applied, u)
    _, f_nan = core.step([np.nan, 1.0])  # not a command: held too
    assert f_nan & P.FLAG_HELD
    assert core.n_held == 4
    # the same as stepping the env with the command every time
    env = RTRobotEnv(context=with_horizon(Context(), 10))
    env.reset(seed=0)
    for _ in range(5):
        env.step(u / np.asarray(env.u_max))
    np.testing.assert_array_equal(core.env.state, env.state)
    ser = core.result().series
    np.testing.assert_array_equal(y1, np.concatenate([ser["q"][1], ser["q_dot"][1]]))  # the ideal sensor: the state


def test_rt_priority_is_range_checked():
    from sosmc_gym.deploy.plant_server import set_rt_priority

    for bad in (0, 100, 1.5, True):
        with pytest.raises(SosmcError, match=r"integer in 1 \.\. 99"):
            set_rt_priority(bad)


def test_plant_core_ends_at_its_horizon():
    core = PlantCore(Context())
    core.start(3)
    flags = [core.step([0.0, 0.0])[1] for _ in range(3)]
    assert [bool(f & P.FLAG_END) for f in flags] == [False, False, True]
    with pytest.raises(SosmcError, match="ended"):
        core.step([0.0, 0.0])


def test_the_loop_without_a_clock_is_the_offline_episode(tmp_path):
    """With every command on time the runner's loop is evaluate()'s episode (measured = true errors here)."""
    rep = run_experiment("sosmc", "sim", 4.0, tmp_path / "run", realtime=False)
    ref = evaluate(make_controller("sosmc"), context=Context())
    assert rep.status == "completed"
    assert rep.steps == 400
    assert rep.missed == 0
    assert rep.rms_r == pytest.approx(ref.rms_r, rel=1e-12)
    assert rep.rms_phi == pytest.approx(ref.rms_phi, rel=1e-12)
    cols, summary = check_log(tmp_path / "run")
    assert len(cols["k"]) == 401
    assert summary["status"] == "completed"
    np.testing.assert_allclose(cols["u_r"][:400], ref.series["u"][:, 0], rtol=1e-12, atol=1e-12)


def test_a_shipped_agent_in_the_loop_is_its_offline_episode(tmp_path):
    """A residual agent runs through its training wrappers on the runner's observations: evaluate()'s episode."""
    pytest.importorskip("stable_baselines3")
    from sosmc_gym.policies.agents import load_agent

    name = "ppo_residual_sosmc_suite2_turning_wide"
    rep = run_experiment(name, "sim", 4.0, tmp_path / "run", realtime=False)
    ref = evaluate(load_agent(name), context=Context())
    assert rep.status == "completed", rep.error
    assert rep.rms_r == pytest.approx(ref.rms_r, rel=1e-12)
    assert rep.rms_phi == pytest.approx(ref.rms_phi, rel=1e-12)


# -- the plant server on a socket (in a thread; the runner's link in this process) ----
class ThreadServer:
    def __init__(self, context: Context | None = None, **kw) -> None:
        self.server = PlantServer(context, port=0, **kw)
        self.stop = threading.Event()
        self.thread = threading.Thread(target=self.server.serve, kwargs={"stop": self.stop.is_set}, daemon=True)

    def __enter__(self) -> ThreadServer:
        self.thread.start()
        return self

    def __exit__(self, *exc) -> None:
        self.stop.set()
        self.thread.join(30)
        self.server.close()

    @property
    def url(self) -> str:
        return f"udp://127.0.0.1:{self.server.address[1]}"


def test_server_holds_missing_commands_and_drops_late_ones():
    with ThreadServer(idle_timeout=5.0) as ts, socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.connect(("127.0.0.1", ts.server.address[1]))
        s.settimeout(10)
        s.send(P.pack(P.Message(kind=P.HELLO, seq=50, Ts=0.01)))
        m0 = P.unpack(s.recv(2048))
        assert (m0.kind, m0.seq) == (P.MEASURE, 0)
        m1, m2 = P.unpack(s.recv(2048)), P.unpack(s.recv(2048))  # no command sent: both steps held
        assert (m1.seq, m2.seq) == (1, 2)
        assert m1.flags & P.FLAG_HELD
        assert m2.flags & P.FLAG_HELD
        assert m2.n_held == 2
        s.send(P.pack(P.Message(kind=P.COMMAND, seq=0, u=(30.0, 0.0))))  # for sample 0: late
        while True:
            m = P.unpack(s.recv(2048))
            if m.seq > 2:
                break
        s.send(P.pack(P.Message(kind=P.COMMAND, seq=m.seq, u=(30.0, 0.0), t_sent=1.0)))  # on time, if we are
        s.send(P.pack(P.Message(kind=P.BYE)))
        deadline = time.monotonic() + 10
        while ts.server.counters.ended.get("bye", 0) == 0 and time.monotonic() < deadline:
            time.sleep(0.01)
    c = ts.server.counters
    assert c.sessions == 1
    assert c.ended == {"bye": 1}
    assert c.late == 1
    assert c.held >= 2
    assert c.steps >= 3


def test_runner_against_server_in_process(tmp_path):
    with ThreadServer() as ts:
        rep = run_experiment("kelly", ts.url, 1.0, tmp_path / "run")
    assert rep.status == "completed", rep.error
    cols, summary = check_log(tmp_path / "run")
    assert rep.steps == 100
    assert len(cols["k"]) == 101
    assert summary["plant"] == ts.url
    assert np.isfinite(cols["r"]).all()
    assert (cols["compute"][:100] >= 0).all()


def test_server_address_errors_are_one_line():
    with pytest.raises(SosmcError, match="not an address of this machine"):
        PlantServer(host="no-such-host.invalid")
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as taken:
        taken.bind(("127.0.0.1", 0))
        with pytest.raises(SosmcError, match=r"cannot listen on udp://127\.0\.0\.1:"):
            PlantServer(port=taken.getsockname()[1])


def test_server_with_a_measurement_delay_serves(tmp_path):
    ctx = Context().replace(delay=3)
    with ThreadServer(ctx) as ts:
        rep = run_experiment("kelly", ts.url, 0.5, tmp_path / "run", context=ctx)
    assert rep.status == "completed", rep.error
    assert rep.steps == 50


def test_runner_refuses_a_plant_of_another_task(tmp_path):
    with ThreadServer(Context.from_alpha(2.0)) as ts:
        rep = run_experiment("kelly", ts.url, 1.0, tmp_path / "run")
    assert rep.status == "plant silent"
    assert "another task" in rep.error
    _, summary = check_log(tmp_path / "run")
    assert summary["steps"] == 0


class Raising:
    """An export-like policy (act, reset) that raises at its fourth sample."""

    def __init__(self) -> None:
        self.n = 0

    def reset(self, **kw) -> None:
        self.n = 0

    def act(self, obs):
        self.n += 1
        if self.n == 4:
            raise RuntimeError("boom\nsecond line")
        return np.zeros(2, dtype=np.float32)


def test_a_policy_that_raises_ends_the_run_with_its_log(tmp_path):
    pol = LoopPolicy("raising", "export", Raising(), {"policy": "raising"})
    rep = run_experiment(pol, "sim", 1.0, tmp_path / "run")
    assert rep.status == "policy error"
    assert rep.error == "the policy raised at sample 3: RuntimeError: boom second line"
    cols, summary = check_log(tmp_path / "run")
    assert len(cols["k"]) == 4
    assert rep.steps == 3
    assert summary["status"] == "policy error"


def test_the_command_reports_a_raising_policy_in_one_line(tmp_path, monkeypatch, capsys):
    from sosmc_gym import cli
    from sosmc_gym.deploy import runner

    monkeypatch.setattr(runner, "load_policy", lambda spec: LoopPolicy(spec, "export", Raising(), {}))
    rc = cli.main(["run-experiment", "--policy", "x", "--duration", "1", "--out", str(tmp_path / "run")])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 1
    assert err[-1].startswith("sosmc-gym run-experiment: error: the policy raised at sample 3: RuntimeError")
    assert len([ln for ln in err if "error" in ln]) == 1
    check_log(tmp_path / "run")


# -- the command line: real-time runs (each asserts the loop ran and logged, never a time) ------------
def test_run_experiment_sim_cli(tmp_path):
    out = cli("run-experiment", "--policy", "sosmc", "--plant", "sim", "--duration", "1", "--out",
              str(tmp_path / "run"))  # fmt: skip
    assert out.returncode == 0, out.stderr
    assert "compute p99" in out.stdout.strip().splitlines()[-2]
    assert "missed deadlines" in out.stdout
    cols, summary = check_log(tmp_path / "run")
    assert summary["steps"] == 100
    assert len(cols["k"]) == 101
    assert (tmp_path / "run" / "episode.png").is_file()
    again = cli("run-experiment", "--duration", "1", "--out", str(tmp_path / "run"))  # claimed: refused
    assert again.returncode == 2
    assert "not empty" in again.stderr
    assert len(again.stderr.splitlines()) == 1


def start_server(*args: str) -> tuple[subprocess.Popen, int]:
    proc = subprocess.Popen(cli_cmd("plant-server", "--port", "0", *args), stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, env=ENV, preexec_fn=die_with_parent)  # fmt: skip
    line = proc.stdout.readline()
    assert "listening on udp://127.0.0.1:" in line, line + proc.stderr.read()
    return proc, int(line.split("udp://127.0.0.1:")[1].split()[0])


def end(proc: subprocess.Popen) -> None:
    if proc.poll() is None:
        proc.kill()
    proc.wait(30)


def test_run_experiment_against_a_plant_server_subprocess(tmp_path):
    proc, port = start_server("--duration", "120", "--sessions", "1")
    try:
        out = cli("run-experiment", "--policy", "kelly", "--plant", f"udp://127.0.0.1:{port}", "--duration", "1",
                  "--out", str(tmp_path / "run"))  # fmt: skip
        assert out.returncode == 0, out.stderr
        _, summary = check_log(tmp_path / "run")
        assert summary["steps"] == 100
        assert summary["status"] == "completed"
        assert "command round trip" in out.stdout
        stdout, _ = proc.communicate(timeout=60)  # --sessions 1: it stops by itself, printing its counters
        assert proc.returncode == 0
        assert "1 sessions (1 horizon), 100 steps" in stdout
    finally:
        end(proc)


def test_plant_server_stops_on_sigterm_with_its_counters():
    proc, _ = start_server("--duration", "120")
    try:
        proc.send_signal(signal.SIGTERM)
        stdout, _ = proc.communicate(timeout=60)
        assert proc.returncode == 0
        assert "stopped by SIGTERM: 0 sessions" in stdout
    finally:
        end(proc)


def test_ctrl_c_writes_the_log(tmp_path):
    out_dir = tmp_path / "run"
    proc = subprocess.Popen(cli_cmd("run-experiment", "--policy", "sosmc", "--duration", "600", "--out",
                                    str(out_dir)), stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            env=ENV, preexec_fn=die_with_parent)  # fmt: skip
    try:
        line = proc.stderr.readline()
        assert "running sosmc on sim" in line, line
        time.sleep(1.0)
        proc.send_signal(signal.SIGINT)
        _, stderr = proc.communicate(timeout=120)
        assert proc.returncode == 130, stderr
        assert "interrupted; the log up to then is in" in stderr
        assert "Traceback" not in stderr
        cols, summary = check_log(out_dir)
        assert summary["status"] == "interrupted"
        assert 0 < summary["steps"] < 60000
        assert len(cols["k"]) in (summary["steps"], summary["steps"] + 1)  # stopped before or after a sample came
        assert np.isfinite(cols["compute"][: summary["steps"]]).all()
    finally:
        end(proc)


@pytest.mark.parametrize(("plant", "message"), [
    ("udp://127.0.0.1:0", "port in 1 .. 65535"),
    ("udp://127.0.0.1:70000", "port must be an integer in 1 .. 65535"),
    ("tcp://127.0.0.1:5005", "'sim' or udp://HOST:PORT"),
    ("udp://no-such-host.invalid:5005", "cannot resolve host"),
    ("udp://127.0.0.1", "give a host and a port"),
])  # fmt: skip
def test_bad_addresses_are_one_line_errors(plant, message, tmp_path):
    with pytest.raises(SosmcError, match=message.replace(".", r"\.").replace("(", r"\(")):
        parse_plant(plant)
    if plant.startswith("tcp"):
        out = cli("run-experiment", "--plant", plant, "--out", str(tmp_path / "run"))
        assert out.returncode == 2
        assert len(out.stderr.splitlines()) == 1
        assert message in out.stderr
        assert not (tmp_path / "run").exists()


def test_nothing_listening_is_a_one_line_error_with_a_log(tmp_path):
    port = free_udp_port()
    out = cli("run-experiment", "--plant", f"udp://127.0.0.1:{port}", "--timeout", "0.5", "--out",
              str(tmp_path / "run"))  # fmt: skip
    assert out.returncode == 1, out.stderr
    assert len(out.stderr.splitlines()) == 2  # the progress line, then the error
    err = out.stderr.splitlines()[-1]
    assert err.startswith("sosmc-gym run-experiment: error: ")
    assert f"127.0.0.1:{port}" in err
    _, summary = check_log(tmp_path / "run")
    assert summary["status"] == "plant silent"
    assert summary["steps"] == 0


def test_a_silent_plant_is_a_one_line_error_with_a_log(tmp_path):
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as mute:  # bound, never answers
        mute.bind(("127.0.0.1", 0))
        rep = run_experiment("sosmc", f"udp://127.0.0.1:{mute.getsockname()[1]}", 1.0, tmp_path / "run", timeout=0.5)
        assert mute.recv(2048)[:4] == P.MAGIC  # the runner said HELLO
    assert rep.status == "plant silent"
    assert "no measurement from udp://127.0.0.1:" in rep.error
    assert "within 0.5 s" in rep.error
    _, summary = check_log(tmp_path / "run")
    assert summary["status"] == "plant silent"
