"""Runs that never lose a result, never hang, never leave workers behind (issue 11), one file/provenance helper (12).

Each test is a regression test of a defect measured on the code before the fix:

1. two runs on one ``--out`` at the same moment: one result was lost;
2. ``SIGKILL``/``SIGTERM`` of a run left its worker processes running, holding the caller's pipe;
3. a policy that sleeps hung the leaderboard; a Ray address that does not answer hung it too;
4. a policy raising ``SystemExit``/``KeyboardInterrupt`` or calling ``os._exit`` ended the whole run;
5. a ``--policy`` that cannot be loaded ran to exit 0 with the reason only in the JSON;
6. a reproduction killed while writing left a partial set, unmarked;
7. an empty output path wrote into the current directory;
12. two atomic writers (one changing the process umask) and a git helper that recorded the user's commit.
"""

from __future__ import annotations

import contextlib
import json
import os
import shutil
import signal
import socket
import subprocess
import sys
import textwrap
import threading
import time
from pathlib import Path

import pytest

from sosmc_gym.bench.leaderboard import parse_user_policy, reference_specs, run_leaderboard
from sosmc_gym.bench.leaderboard.policies import REFERENCE_LABEL
from sosmc_gym.bench.reproduce.experiments import Grid
from sosmc_gym.bench.scenarios import get_scenario
from sosmc_gym.cli import main
from sosmc_gym.errors import SosmcError

#: The tiny leaderboard of these tests: one scenario, reference controllers only, no plots.
TINY = ["-s", "nominal", "--no-agents", "--no-ilc", "--no-plots", "--no-progress"]

#: A tiny reproduction: a handful of runs, no figures, in this process.
TINY_GRID = Grid(name="tiny", alphas=(0.3, 1.0), tau_es=(2.5e-3,), tau_ms=(8.816e-3,), horizon_alphas=(1.0,),
                 gammas=(0.0,), fig5_gammas=(0.0,), alpha_tol=0.5, tau_rel_tol=1.0)  # fmt: skip
REPRO = {"grid": TINY_GRID, "revolutions": 0, "workers": 1, "progress": False, "make_figures": False}

POLICIES = '''
import os
import time
from pathlib import Path

import numpy as np

CALLS = []


def sleeper(obs):
    """Announces itself (a file named after its process), then sleeps far beyond any test."""
    mark = os.environ.get("SOSMC_TEST_MARKS")
    if mark:
        Path(mark, f"started-{os.getpid()}-{time.monotonic_ns()}").touch()
    time.sleep(120)
    return np.zeros(2, dtype=np.float32)


sleeper_b = sleeper


def nap(mark):
    """A task that announces itself, then sleeps."""
    Path(mark, f"started-{os.getpid()}").touch()
    time.sleep(120)


def exits(obs):
    raise SystemExit(3)


def interrupts(obs):
    raise KeyboardInterrupt("the policy's own")


def hard_exit(obs):
    os._exit(7)


class BreaksAfterFirst:
    """A factory: the first policy it makes is fine, every later one fails to build."""

    def __init__(self, alpha=1.0):
        CALLS.append(alpha)
        if len(CALLS) > 1:
            raise RuntimeError("weights file vanished")

    def __call__(self, obs):
        return np.zeros(2, dtype=np.float32)
'''


@pytest.fixture
def policies(tmp_path, monkeypatch):
    """A module of misbehaving policies, importable here and in spawned workers (PYTHONPATH)."""
    name = f"reliability_policies_{os.getpid()}"
    folder = tmp_path / "mods"
    folder.mkdir()
    (folder / f"{name}.py").write_text(textwrap.dedent(POLICIES))
    monkeypatch.syspath_prepend(str(folder))
    monkeypatch.setenv("PYTHONPATH", os.pathsep.join([str(folder), os.environ.get("PYTHONPATH", "")]))
    return name


def _ref():
    return [s for s in reference_specs() if s.label == REFERENCE_LABEL]


def _runs(lb, label):
    p = next(p for p in lb.report["policies"] if p["label"] == label)
    return [r for entry in p["scenarios"].values() for r in entry["runs"]]


# ---------------------------------------------------------------------------
# 12. one atomic writer, one claim, one provenance helper


def test_atomic_write_never_touches_the_umask_and_is_thread_safe(tmp_path, monkeypatch):
    from sosmc_gym.files import UMASK, atomic_write

    def no_umask(mask):
        raise AssertionError("os.umask changes the umask of every thread of the process")

    monkeypatch.setattr(os, "umask", no_umask)
    errors = []

    def writer(i):
        try:
            for k in range(20):
                atomic_write(tmp_path / f"f{i}.txt", f"{i}:{k}")
        except BaseException as exc:
            errors.append(exc)

    threads = [threading.Thread(target=writer, args=(i,)) for i in range(6)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert not errors
    assert sorted(p.name for p in tmp_path.iterdir()) == [f"f{i}.txt" for i in range(6)]  # no temporary file
    assert all((tmp_path / f"f{i}.txt").read_text() == f"{i}:19" for i in range(6))
    assert {(tmp_path / f"f{i}.txt").stat().st_mode & 0o777 for i in range(6)} == {0o666 & ~UMASK}


def test_claim_dir_is_one_atomic_step_under_a_thread_race(tmp_path):
    from sosmc_gym.files import claim_dir

    out = tmp_path / "res"
    n = 8
    barrier = threading.Barrier(n)
    got, errors = [], []

    def run():
        try:
            barrier.wait(10)
            with claim_dir(out, next_free=True) as claim:
                claim.write("result.txt", str(threading.get_ident()))
                got.append(claim.path)
        except BaseException as exc:
            errors.append(exc)

    threads = [threading.Thread(target=run) for _ in range(n)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert not errors
    assert sorted(got) == sorted([out] + [tmp_path / f"res-{i}" for i in range(2, n + 1)])  # 8 distinct folders
    for d in got:
        assert sorted(p.name for p in d.iterdir()) == ["result.txt"]  # no marker, no lock, no temp file left


def test_claim_dir_refuses_a_directory_another_run_writes(tmp_path):
    from sosmc_gym.files import claim_dir

    out = tmp_path / "res"
    first = claim_dir(out)
    assert (out / ".incomplete").is_file()
    with pytest.raises(SosmcError, match=rf"being written by another run \(pid {os.getpid()} "):
        claim_dir(out)
    with pytest.raises(SosmcError, match="being written by another run"):
        claim_dir(out, force=True)  # force overwrites a result, never a run in progress
    second = claim_dir(out, next_free=True)
    assert second.path == tmp_path / "res-2"
    second.release()
    first.write("a.txt", "a")
    first.complete()
    assert sorted(p.name for p in out.iterdir()) == ["a.txt"]
    with pytest.raises(SosmcError, match="is not empty"):
        claim_dir(out)


KILLED_WRITER = '''
import os, signal, sys
from sosmc_gym.files import claim_dir
claim = claim_dir(sys.argv[1])
claim.write("fig2_alpha.csv", "partial")
claim.write("sub/more.csv", "partial")
open(os.path.join(sys.argv[1], ".report.md.abc123.tmp"), "w").write("half a file")
os.kill(os.getpid(), signal.SIGKILL)
'''


def test_a_killed_writer_leaves_a_marked_set_that_the_next_claim_replaces(tmp_path):
    from sosmc_gym.files import claim_dir, is_incomplete

    out = tmp_path / "res"
    proc = subprocess.run([sys.executable, "-c", KILLED_WRITER, str(out)], capture_output=True, timeout=60)
    assert proc.returncode == -signal.SIGKILL
    assert is_incomplete(out)
    marker = json.loads((out / ".incomplete").read_text())
    assert marker["files"] == ["fig2_alpha.csv", "sub/more.csv"]
    (out / "keep.txt").write_text("not listed: not deleted")
    claim = claim_dir(out)  # no force needed: the writer is gone (its lock died with it)
    assert claim.replaced == "incomplete"
    assert not (out / "fig2_alpha.csv").exists()
    assert not (out / "sub" / "more.csv").exists()
    assert not list(out.glob(".*.tmp"))
    claim.write("fig2_alpha.csv", "complete")
    claim.complete()
    assert not is_incomplete(out)
    assert (out / "keep.txt").exists()


def _git(cwd: Path, *args: str) -> str:
    cmd = ["git", "-c", "user.name=t", "-c", "user.email=t@example.invalid", "-c", "commit.gpgsign=false", *args]
    return subprocess.run(cmd, cwd=cwd, capture_output=True, text=True, check=True).stdout.strip()


def _repo(root: Path, package_dir: str, project: str) -> Path:
    """A git repository with a ``sosmc_gym`` package at ``package_dir`` and a pyproject of ``project``."""
    pkg = root / package_dir / "sosmc_gym"
    pkg.mkdir(parents=True)
    (pkg / "__init__.py").write_text('__version__ = "0"\n')
    (root / "pyproject.toml").write_text(f'[project]\nname = "{project}"\nversion = "1"\n')
    _git(root, "init", "-q")
    _git(root, "add", "-A")
    _git(root, "commit", "-q", "-m", "x")
    return pkg / "__init__.py"


def test_git_commit_is_only_the_packages_own(tmp_path):
    if shutil.which("git") is None:
        pytest.skip("git is not installed")
    from sosmc_gym.provenance import git_commit

    # a wheel installed in a virtual environment inside the user's own repository
    installed = _repo(tmp_path / "user", ".venv/lib/python3/site-packages", "my-robot-project")
    assert git_commit(installed) is None, "the user's commit is not the package's"
    # the package's own checkout, clean then with a tracked file changed
    own = _repo(tmp_path / "own", "", "sosmc-gym")
    sha = _git(tmp_path / "own", "rev-parse", "HEAD")
    assert git_commit(own) == {"commit": sha, "dirty": False}
    own.write_text('__version__ = "1"\n')
    assert git_commit(own) == {"commit": sha, "dirty": True}
    # a checkout laid out like ours but of another project
    other = _repo(tmp_path / "other", "", "not-sosmc")
    assert git_commit(other) is None


def test_training_records_the_same_commit_as_the_leaderboard():
    from sosmc_gym.baselines.train import git_commit as train_commit

    from sosmc_gym.provenance import git_commit

    info = git_commit()
    assert train_commit() == (None if info is None else info["commit"] + ("+dirty" if info["dirty"] else ""))


def test_machine_info_reads_versions_without_importing():
    from sosmc_gym.provenance import machine_info

    before = set(sys.modules)
    info = machine_info()
    assert {"platform", "cpu", "cpu_count", "python", "numpy", "gymnasium", "numba", "torch"} <= set(info)
    assert "torch" in before or "torch" not in sys.modules  # reported from the metadata, not imported


# ---------------------------------------------------------------------------
# 7. an empty output path


def test_empty_output_path_is_refused_by_the_library(tmp_path, monkeypatch):
    from sosmc_gym.bench.reproduce import reproduce
    from sosmc_gym.files import claim_dir

    monkeypatch.chdir(tmp_path)
    with pytest.raises(SosmcError, match="path is empty"):
        claim_dir("")
    with pytest.raises(SosmcError, match="path is empty"):
        claim_dir("  ")
    with pytest.raises(TypeError, match=r"str or os\.PathLike"):
        claim_dir(3)  # type: ignore[arg-type]
    with pytest.raises(SosmcError, match="path is empty"):
        reproduce("", grid=TINY_GRID, revolutions=0, workers=1, progress=False, make_figures=False)
    assert list(tmp_path.iterdir()) == []  # nothing written into the current directory


def test_empty_out_is_refused_by_the_leaderboard_command(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    assert main(["leaderboard", "--out", "", *TINY, "-j", "1"]) == 2
    assert "empty" in capsys.readouterr().err
    assert list(tmp_path.iterdir()) == []


# ---------------------------------------------------------------------------
# 1. two runs on one --out at the same moment


def test_two_leaderboard_commands_racing_on_one_out_both_keep_their_result(tmp_path, monkeypatch, capsys):
    """Two runs (threads) reach the writing step together: one gets DIR, the other DIR-2.

    The episodes are not what races: both runs return one precomputed leaderboard, so that
    the test is about choosing, claiming and writing the directory only.
    """
    import sosmc_gym.bench.leaderboard as lb_pkg
    from sosmc_gym.bench.leaderboard import output

    lb = run_leaderboard(_ref(), [get_scenario("nominal")], jobs=1)
    monkeypatch.setattr(lb_pkg, "run_leaderboard", lambda *args, **kwargs: lb)
    real = output.write_results
    barrier = threading.Barrier(2)

    def write_together(*args, **kwargs):  # both runs have chosen their directory when they get here
        barrier.wait(30)
        return real(*args, **kwargs)

    monkeypatch.setattr(output, "write_results", write_together)
    out = tmp_path / "res"
    codes = []
    threads = [threading.Thread(target=lambda: codes.append(main(["leaderboard", "--out", str(out), *TINY, "-j", "1"])))
               for _ in range(2)]  # fmt: skip
    for t in threads:
        t.start()
    for t in threads:
        t.join(60)
    assert codes == [0, 0]
    printed = capsys.readouterr()
    assert printed.out.count("wrote ") == 2
    created = sorted(p.name for p in tmp_path.iterdir())
    assert created == ["res", "res-2"], "a second run on the same --out must write DIR-2, never DIR"
    for d in (out, tmp_path / "res-2"):
        assert sorted(p.name for p in d.iterdir()) == ["leaderboard.csv", "leaderboard.json", "leaderboard.md"]
        json.loads((d / "leaderboard.json").read_text())


RACER = """
import os, sys, time
from pathlib import Path
import sosmc_gym.bench.leaderboard.output as output
from sosmc_gym.cli import main

real, meet = output.write_results, Path(sys.argv[1])
def write_together(*args, **kwargs):  # this run has chosen its directory: wait for the other one
    (meet / str(os.getpid())).touch()
    deadline = time.monotonic() + 60
    while len(list(meet.iterdir())) < 2 and time.monotonic() < deadline:
        time.sleep(0.01)
    return real(*args, **kwargs)
output.write_results = write_together
sys.exit(main(sys.argv[2:]))
"""


@pytest.mark.slow
def test_two_leaderboard_processes_racing_on_one_out_both_keep_their_result(tmp_path):
    """Two ``sosmc-gym leaderboard`` processes reach the writing step together: one gets DIR, the other DIR-2."""
    meet = tmp_path / "meet"
    meet.mkdir()
    out = tmp_path / "res"
    cmd = [sys.executable, "-c", RACER, str(meet), "leaderboard", "--out", str(out), *TINY, "-j", "1"]
    procs = [subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=tmp_path)
             for _ in range(2)]  # fmt: skip
    results = [p.communicate(timeout=120) for p in procs]
    assert [p.returncode for p in procs] == [0, 0], results
    assert len(list(meet.iterdir())) == 2, "the two runs did not meet"
    assert sum(o.count("wrote ") for o, _ in results) == 2
    created = sorted(p.name for p in tmp_path.iterdir() if p.name.startswith("res"))
    assert created == ["res", "res-2"], "a second run on the same --out must write DIR-2, never DIR"
    for d in (out, tmp_path / "res-2"):
        assert sorted(p.name for p in d.iterdir()) == ["leaderboard.csv", "leaderboard.json", "leaderboard.md"]
        json.loads((d / "leaderboard.json").read_text())
    assert any("already holds a result or is being written; writing to" in e for _, e in results)


def test_a_second_reproduction_on_a_busy_out_fails_clearly(tmp_path, monkeypatch):
    import sosmc_gym.bench.reproduce as repro

    real = repro.run_specs
    started, go = threading.Event(), threading.Event()

    def held(*args, **kwargs):
        if threading.current_thread().name == "first":  # only the first run waits, mid-run
            started.set()
            go.wait(60)
        return real(*args, **kwargs)

    monkeypatch.setattr(repro, "run_specs", held)
    out = tmp_path / "out"
    done = []
    first = threading.Thread(target=lambda: done.append(repro.reproduce(out, **REPRO)), name="first")
    first.start()
    try:
        assert started.wait(60)
        with pytest.raises(SosmcError, match="being written by another run"):
            repro.reproduce(out, **REPRO)
    finally:
        go.set()
        first.join(120)
    assert len(done) == 1
    assert (out / "report.md").is_file()
    assert not (out / ".incomplete").exists()


# ---------------------------------------------------------------------------
# 6. a reproduction cut short while writing


def test_an_interrupted_reproduction_is_marked_and_a_rerun_replaces_it(tmp_path, monkeypatch):
    import sosmc_gym.bench.reproduce as repro

    real = repro.rows_to_csv
    calls = []

    def fourth_write_interrupted(*args, **kwargs):
        calls.append(1)
        if len(calls) == 4:
            raise KeyboardInterrupt  # Ctrl-C while the result files are being written
        return real(*args, **kwargs)

    monkeypatch.setattr(repro, "rows_to_csv", fourth_write_interrupted)
    out = tmp_path / "out"
    with pytest.raises(KeyboardInterrupt):
        repro.reproduce(out, **REPRO)
    assert (out / ".incomplete").is_file(), "a partial result set must be marked incomplete"
    assert json.loads((out / ".incomplete").read_text())["files"] == ["fig2_alpha.csv", "fig3_tau_e.csv",
                                                                      "fig4_tau_m.csv"]  # fmt: skip
    assert not (out / "report.md").exists()
    monkeypatch.setattr(repro, "rows_to_csv", real)
    rep = repro.reproduce(out, **REPRO)  # no --force needed: the partial set is replaced
    names = sorted(p.name for p in out.iterdir())
    assert ".incomplete" not in names
    assert not [n for n in names if n.endswith(".tmp") or n == ".lock"]
    assert {"fig2_alpha.csv", "stability_edges.csv", "claims.json", "report.md"} <= set(names)
    assert {p.name for p in rep.files} == set(names)


# ---------------------------------------------------------------------------
# 3. timeouts: a sleeping policy, a Ray address that does not answer


@pytest.mark.parametrize("jobs", [1, 2])
def test_a_sleeping_policy_times_out_and_the_run_completes(policies, jobs):
    from sosmc_gym.bench.backends import warm_simulation_kernels

    # 5 s: the sleeper (120 s) always hits it; a reference episode (a few hundredths of a second
    # warm) cannot, even on a loaded machine: the pool's fresh worker loads the compiled kernels
    # before the clock starts, and this process (jobs=1 runs here) is warmed like one
    warm_simulation_kernels()
    specs = [*_ref(), parse_user_policy(f"{policies}:sleeper")]
    t0 = time.monotonic()
    lb = run_leaderboard(specs, [get_scenario("nominal")], jobs=jobs, episode_timeout=5.0)
    assert time.monotonic() - t0 < 60
    (run,) = _runs(lb, f"{policies}:sleeper")
    assert run["reason"] == "timeout after 5 s"
    assert run["error_kind"] == "timeout"
    assert run["diverged"]
    (ref,) = _runs(lb, REFERENCE_LABEL)
    assert not ref["diverged"]
    assert not ref["error"]


def _start_fails_after(monkeypatch, n_ok: int) -> None:
    """Worker processes of the local pool start ``n_ok`` times, then starting one raises (as EAGAIN would)."""
    from multiprocessing.context import SpawnProcess

    real, calls = SpawnProcess.start, []

    def start(self):
        calls.append(1)
        if len(calls) > n_ok:
            raise RuntimeError("cannot start a worker (test)")
        return real(self)

    monkeypatch.setattr(SpawnProcess, "start", start)


def test_a_pool_whose_worker_cannot_start_fails_its_tasks_instead_of_hanging(monkeypatch):
    from sosmc_gym.bench.backends import LocalBackend, PoolFailed

    _start_fails_after(monkeypatch, 0)
    pool = LocalBackend(2)
    try:
        failures = []
        for i in range(3):
            # the manager may fail before or after a submit: either submit raises, or its future fails
            try:
                fut = pool.submit(abs, -i)
            except PoolFailed as exc:
                failures.append(exc)
                continue
            with pytest.raises(PoolFailed, match=r"^the worker pool failed: RuntimeError: cannot start a worker"):
                fut.result(timeout=30)  # a regression times out here instead of hanging the test
            failures.append(fut.exception())
        assert len(failures) == 3
        assert all(str(e).startswith("the worker pool failed: RuntimeError: cannot start a worker") for e in failures)
        assert all(isinstance(e.__cause__, RuntimeError) for e in failures if e.__cause__ is not None)
        assert any(isinstance(e.__cause__, RuntimeError) for e in failures)
        with pytest.raises(PoolFailed, match="the worker pool failed: RuntimeError"):
            pool.submit(abs, -1)  # at once: the pool is marked broken
    finally:
        pool.terminate()


def test_a_pool_that_fails_mid_run_fails_its_running_task_and_map_raises(monkeypatch):
    from sosmc_gym.bench.backends import LocalBackend, PoolFailed

    _start_fails_after(monkeypatch, 1)  # the first worker starts, the second cannot
    pool = LocalBackend(2)
    box: list[BaseException] = []

    def run() -> None:
        try:
            pool.map(time.sleep, [30, 30, 30])
        except BaseException as exc:
            box.append(exc)

    t = threading.Thread(target=run, daemon=True)
    t.start()
    t.join(30)
    pool.terminate()
    assert not t.is_alive(), "map hung on a failed pool"
    assert isinstance(box[0], PoolFailed), box
    assert str(box[0]).startswith("the worker pool failed: RuntimeError: cannot start a worker")


def test_episode_timeout_option_of_the_command(policies, tmp_path, capsys):
    out = tmp_path / "res"
    assert main(["leaderboard", "--out", str(out), *TINY, "-j", "1", "--episode-timeout", "1",
                 "--policy", f"{policies}:sleeper"]) == 0  # fmt: skip
    rep = json.loads((out / "leaderboard.json").read_text())
    assert rep["provenance"]["episode_timeout_s"] == 1.0
    p = next(p for p in rep["policies"] if p["label"] == f"{policies}:sleeper")
    assert p["scenarios"]["nominal"]["runs"][0]["reason"] == "timeout after 1 s"
    assert "timeout after 1 s" in (out / "leaderboard.md").read_text()
    capsys.readouterr()
    assert main(["leaderboard", "--out", str(out), *TINY, "--episode-timeout", "0"]) == 2
    assert "--episode-timeout" in capsys.readouterr().err


def test_the_commands_default_episode_timeout_is_the_librarys():
    from sosmc_gym.bench.leaderboard.run import DEFAULT_EPISODE_TIMEOUT
    from sosmc_gym.cli import build_parser

    args = build_parser(load=["leaderboard"]).parse_args(["leaderboard"])
    assert args.episode_timeout == DEFAULT_EPISODE_TIMEOUT == 600.0


def _closed_port() -> int:
    s = socket.socket()
    s.bind(("127.0.0.1", 0))
    port = s.getsockname()[1]
    s.close()
    return port


def test_a_ray_address_that_does_not_answer_fails_fast_with_one_line(tmp_path):
    pytest.importorskip("ray")
    address = f"127.0.0.1:{_closed_port()}"
    t0 = time.monotonic()
    proc = subprocess.run([sys.executable, "-m", "sosmc_gym.cli", "leaderboard", "--out", "/nonexistent/never",
                           *TINY, "--backend", "ray", "--address", address],
                          capture_output=True, text=True, timeout=90, cwd=tmp_path)  # fmt: skip
    assert time.monotonic() - t0 < 60
    assert proc.returncode == 2, proc.stderr
    error = [line for line in proc.stderr.splitlines() if "error" in line]
    assert len(error) == 1, proc.stderr  # one line (the others say which policies were skipped)
    assert error[0].startswith("sosmc-gym leaderboard: error: cannot connect to the Ray cluster at address=")
    assert f"{address}: connection refused" in error[0]


def test_ray_init_that_never_returns_is_bounded(monkeypatch):
    from sosmc_gym.bench import backends

    class NeverAnswers:
        __version__ = "0"

        @staticmethod
        def is_initialized():
            return False

        @staticmethod
        def init(**kwargs):
            time.sleep(60)

    monkeypatch.setattr(backends.ray, "import_ray", lambda: NeverAnswers)  # init_ray looks it up in its module
    server = socket.socket()
    server.bind(("127.0.0.1", 0))
    server.listen(1)  # accepts the TCP connection, never speaks Ray
    try:
        t0 = time.monotonic()
        with pytest.raises(SosmcError, match=r"ray\.init did not finish within 2 s"):
            backends.init_ray(f"127.0.0.1:{server.getsockname()[1]}", connect_timeout=2.0)
        assert time.monotonic() - t0 < 10
    finally:
        server.close()


# ---------------------------------------------------------------------------
# 4. a policy that exits, interrupts or kills its worker


def test_exiting_policies_are_recorded_and_the_run_completes_in_workers(policies):
    names = ("exits", "interrupts", "hard_exit")
    specs = [*_ref(), *[parse_user_policy(f"{policies}:{n}") for n in names]]
    lb = run_leaderboard(specs, [get_scenario("nominal")], jobs=2)
    assert lb.scores[0].label == REFERENCE_LABEL
    errors = {n: [r["error"] for r in _runs(lb, f"{policies}:{n}")] for n in names}
    assert all(len(e) == 1 for e in errors.values())
    assert all("SystemExit: 3" in e for e in errors["exits"])
    assert all("KeyboardInterrupt: the policy's own" in e for e in errors["interrupts"])
    assert all("died while running the task (exit code 7)" in e for e in errors["hard_exit"])
    assert {r["error_kind"] for r in _runs(lb, f"{policies}:hard_exit")} == {"worker"}
    assert all(not r["error"] for r in _runs(lb, REFERENCE_LABEL))


def test_exiting_policies_are_recorded_in_this_process(policies, tmp_path, capsys):
    out = tmp_path / "res"
    assert main(["leaderboard", "--out", str(out), *TINY, "-j", "1",
                 "--policy", f"{policies}:exits", "--policy", f"{policies}:interrupts"]) == 0  # fmt: skip
    rep = json.loads((out / "leaderboard.json").read_text())
    errors = {p["label"]: p["scenarios"]["nominal"]["runs"][0]["error"] for p in rep["policies"]}
    assert "SystemExit: 3" in errors[f"{policies}:exits"]
    assert "KeyboardInterrupt" in errors[f"{policies}:interrupts"]
    assert errors[REFERENCE_LABEL] == ""


# ---------------------------------------------------------------------------
# 5. a policy that cannot be loaded


def test_a_user_policy_that_cannot_be_loaded_fails_before_the_run(tmp_path, capsys):
    bad = tmp_path / "truncated.zip"
    bad.write_bytes(b"PK\x03\x04\x14\x00\x00\x00\x08\x00" + b"\x00" * 7)  # a zip cut short
    out = tmp_path / "res"
    t0 = time.monotonic()
    assert main(["leaderboard", "--out", str(out), *TINY, "-j", "1", "--policy", str(bad)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1, err
    assert "truncated.zip" in err[0]
    assert not out.exists()
    assert time.monotonic() - t0 < 30  # before the run


def test_a_policy_that_fails_to_build_on_every_episode_is_reported(policies, tmp_path, capsys):
    out = tmp_path / "res"
    label = f"{policies}:BreaksAfterFirst"
    assert main(["leaderboard", "--out", str(out), *TINY, "-j", "1", "--policy", label]) == 0
    printed = capsys.readouterr()
    msg = "could not be built or loaded on any scenario"
    assert f"{label}: {msg}" in " ".join(printed.err.split())
    assert "RuntimeError: weights file vanished" in printed.err
    assert "could not be built or loaded, every run counted as diverged" in " ".join(printed.out.split())  # caption
    md = (out / "leaderboard.md").read_text()
    assert "## Policies that could not be built or loaded" in md
    assert f"- {label}: RuntimeError: weights file vanished" in md


# ---------------------------------------------------------------------------
# 2. a killed run leaves no worker behind


def _group(sid: int) -> list[int]:
    """Live processes of the session ``sid`` (zombies excluded): the tests start the run as a session leader, and
    its workers lead process groups of their own in that session."""
    out = []
    for d in Path("/proc").iterdir():
        if not d.name.isdigit():
            continue
        try:
            stat = (d / "stat").read_text()
        except OSError:
            continue
        fields = stat[stat.rindex(")") + 2:].split()  # after "pid (comm) "
        if fields[0] != "Z" and int(fields[3]) == sid:
            out.append(int(d.name))
    return out


def _wait_for_marks(proc: subprocess.Popen, marks: Path, n: int) -> None:
    deadline = time.monotonic() + 60
    while len(list(marks.iterdir())) < n:  # the workers are inside their sleeping tasks
        assert proc.poll() is None, proc.stderr.read().decode()
        assert time.monotonic() < deadline, "the workers never started their tasks"
        time.sleep(0.05)


def _assert_group_ends(proc: subprocess.Popen, sig: int) -> None:
    """Send ``sig`` to ``proc``: its stdout must reach EOF and its whole process group end, at once."""
    workers = [p for p in _group(proc.pid) if p != proc.pid]
    assert len(workers) >= 2
    os.kill(proc.pid, sig)
    got: list[bytes] = []
    reader = threading.Thread(target=lambda: got.append(proc.stdout.read()), daemon=True)
    reader.start()
    reader.join(15)
    assert not reader.is_alive(), "a reader of the run's stdout must get EOF (no worker holds the pipe)"
    deadline = time.monotonic() + 10
    while _group(proc.pid) and time.monotonic() < deadline:
        time.sleep(0.05)
    assert _group(proc.pid) == [], "every worker process must end with the run"


@contextlib.contextmanager
def _own_group(proc: subprocess.Popen):
    """Kill whatever is left of the process group this test started (and only that)."""
    try:
        yield proc
    finally:
        for pid in _group(proc.pid):
            with contextlib.suppress(ProcessLookupError, PermissionError):
                os.kill(pid, signal.SIGKILL)
        proc.stdout.close()
        proc.stderr.close()
        if proc.poll() is None:
            proc.kill()
        proc.wait(10)


POOL_PARENT = """
import contextlib, sys
from sosmc_gym.bench.backends import LocalBackend
import {module} as tasks
try:
    from sosmc_gym.bench.backends import handle_signals
except ImportError:  # the code before the fix: SIGTERM's default action
    handle_signals = contextlib.nullcontext

with handle_signals(), LocalBackend(2) as pool:
    futures = [pool.submit(tasks.nap, sys.argv[1]) for _ in range(2)]
    print("submitted", flush=True)
    for f in futures:
        f.result()
"""


@pytest.mark.skipif(not Path("/proc/self/stat").exists(), reason="needs /proc (Linux)")
@pytest.mark.parametrize("sig", [signal.SIGKILL, signal.SIGTERM], ids=["SIGKILL", "SIGTERM"])
def test_busy_pool_workers_die_with_their_parent(policies, tmp_path, sig):
    marks = tmp_path / "marks"
    marks.mkdir()
    proc = subprocess.Popen([sys.executable, "-c", POOL_PARENT.format(module=policies), str(marks)],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, start_new_session=True, cwd=tmp_path)
    with _own_group(proc):
        _wait_for_marks(proc, marks, 2)
        _assert_group_ends(proc, sig)
        assert proc.wait(10) == (-signal.SIGKILL if sig == signal.SIGKILL else 1)  # Interrupted: a traceback, 1


@pytest.mark.slow
@pytest.mark.skipif(not Path("/proc/self/stat").exists(), reason="needs /proc (Linux)")
@pytest.mark.parametrize("sig", [signal.SIGKILL, signal.SIGTERM], ids=["SIGKILL", "SIGTERM"])
def test_killing_a_leaderboard_kills_its_workers_and_closes_the_pipe(policies, tmp_path, sig):
    """``sosmc-gym leaderboard -j 2`` with two sleeping policies, killed while both workers run them."""
    marks = tmp_path / "marks"
    marks.mkdir()
    env = {**os.environ, "SOSMC_TEST_MARKS": str(marks)}
    cmd = [sys.executable, "-m", "sosmc_gym.cli", "leaderboard", "--out", str(tmp_path / "res"), *TINY, "-j", "2",
           "--policy", f"{policies}:sleeper", "--policy", f"{policies}:sleeper_b"]  # fmt: skip
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, start_new_session=True, env=env,
                            cwd=tmp_path)  # fmt: skip
    with _own_group(proc):
        _wait_for_marks(proc, marks, 2)
        _assert_group_ends(proc, sig)
        code = proc.wait(10)
        assert code == (-signal.SIGKILL if sig == signal.SIGKILL else 128 + signal.SIGTERM)
        if sig == signal.SIGTERM:
            assert "terminated by SIGTERM" in proc.stderr.read().decode()
        assert not (tmp_path / "res").exists()  # nothing claimed: the results come after the run


@pytest.mark.slow
@pytest.mark.skipif(not Path("/proc/self/stat").exists(), reason="needs /proc (Linux)")
def test_killing_a_reproduction_kills_its_workers_and_a_rerun_replaces_the_set(tmp_path):
    out = tmp_path / "out"
    cmd = [sys.executable, "-m", "sosmc_gym.cli", "reproduce", "--out", str(out), "--grid", "quick",
           "--revolutions", "0", "--workers", "2", "--no-figures", "--no-progress"]  # fmt: skip
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, start_new_session=True, cwd=tmp_path)
    with _own_group(proc):
        deadline = time.monotonic() + 60
        while len([p for p in _group(proc.pid) if p != proc.pid]) < 3:  # the resource tracker and two workers
            assert proc.poll() is None, proc.stderr.read().decode()
            assert time.monotonic() < deadline
            time.sleep(0.05)
        assert (out / ".incomplete").is_file()  # claimed for the whole run
        _assert_group_ends(proc, signal.SIGKILL)
    assert (out / ".incomplete").is_file()
    rerun = subprocess.run(cmd, capture_output=True, text=True, timeout=600, cwd=tmp_path)
    assert rerun.returncode == 0, rerun.stderr
    assert not (out / ".incomplete").exists()
    assert (out / "report.md").is_file()
