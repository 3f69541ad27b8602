"""Edges of the environments' API (issue 30): horizons through gym.make, sizes, vector resets, the compile
cache, rendering without pygame, run_episode's inputs and a context's initial estimate."""

from __future__ import annotations

import sys
import warnings

import gymnasium as gym
import numpy as np
import pytest

import sosmc_gym as sg
from sosmc_gym.errors import SosmcError
from sosmc_gym.sim.context import Context

IDS = ("RTRobot-v0", "RTRobotRigid-v0", "RTRobotResidual-v0")

# --- the registered limit follows the context's horizon ---------------------------------------------------
LONG_CONTEXTS = {
    "Ts_5ms": Context().replace(Ts=0.005),  # 800 samples
    "3_revolutions": Context().replace(n_revolutions=3.0),  # 600 samples
    "period_3s": Context().replace(**{"path.period": 3.0}),  # 600 samples
}


def _run(env, policy):
    obs, _ = env.reset(seed=0)
    n = 0
    while True:
        obs, _, terminated, truncated, info = env.step(policy(obs))
        n += 1
        if terminated or truncated:
            return n, terminated, truncated, info


@pytest.mark.parametrize("env_id", IDS)
@pytest.mark.parametrize("name", list(LONG_CONTEXTS))
def test_gym_make_runs_the_contexts_whole_horizon(env_id, name):
    ctx = LONG_CONTEXTS[name]
    assert ctx.n_steps > 400
    env = gym.make(env_id, context=ctx)
    assert env.spec.max_episode_steps == ctx.n_steps
    if env_id == "RTRobotResidual-v0":
        policy = lambda obs: np.zeros(2, dtype=np.float32)  # noqa: E731  (SOSMC gamma = 100 alone)
    else:
        ctrl = sg.AdaptiveSOSMC(gamma=100.0)
        policy = ctrl.act
    n, terminated, truncated, info = _run(env, policy)
    assert (n, terminated, truncated) == (ctx.n_steps, False, True)
    assert info["rms_r"] is not None
    assert 0 < info["rms_r"] < 1e-3
    assert info["rms_phi"] is not None


def test_gym_make_limit_follows_a_context_given_at_reset():
    env = gym.make("RTRobot-v0")
    assert env.spec.max_episode_steps == 400
    ctx = LONG_CONTEXTS["3_revolutions"]
    ctrl = sg.AdaptiveSOSMC(gamma=100.0)
    obs, _ = env.reset(seed=0, options={"context": ctx})
    for k in range(1, 601):
        obs, _, terminated, truncated, info = env.step(ctrl.act(obs))
        assert not terminated
        assert truncated == (k == 600)
    assert info["rms_r"] is not None


def test_an_explicit_max_episode_steps_is_honoured():
    env = gym.make("RTRobot-v0", context=LONG_CONTEXTS["Ts_5ms"], max_episode_steps=300)
    n, terminated, truncated, info = _run(env, sg.AdaptiveSOSMC(gamma=100.0).act)
    assert (n, terminated, truncated) == (300, False, True)
    assert "rms_r" not in info  # cut by the user's limit before the env's horizon: no metric
    envs = gym.make_vec("RTRobot-v0", num_envs=2, vectorization_mode="vector_entry_point",
                        context=LONG_CONTEXTS["Ts_5ms"])  # fmt: skip
    assert {c.n_steps for c in envs.contexts} == {800}  # the vector entry point takes the same input


# --- bounded sizes --------------------------------------------------------------------------------------
@pytest.mark.parametrize("make", ["vector", "residual", "scaled", "sb3"])
def test_num_envs_and_num_threads_are_bounded(make):
    from sosmc_gym.envs.residual_vec import RTRobotResidualVectorEnv, RTRobotScaledVectorEnv
    from sosmc_gym.envs.vector_env import MAX_NUM_ENVS, RTRobotVectorEnv, max_num_threads

    if make == "sb3":
        pytest.importorskip("stable_baselines3")
        from sosmc_gym.envs.sb3_vec import make_sb3_vec_env as cls
    else:
        cls = {"vector": RTRobotVectorEnv, "residual": RTRobotResidualVectorEnv,
               "scaled": RTRobotScaledVectorEnv}[make]  # fmt: skip
    assert MAX_NUM_ENVS == 2**20
    with pytest.raises(SosmcError, match=r"num_envs must be at most 1048576 .* got 1000000000"):
        cls(num_envs=10**9)  # refused before any allocation (it used to allocate for minutes)
    with pytest.raises(SosmcError, match=rf"num_threads must be at most {max_num_threads()} .* got 1000000"):
        cls(num_envs=2, num_threads=10**6)
    env = cls(num_envs=2, num_threads=max_num_threads())  # the bound itself is fine
    env.close()


def test_max_num_threads_is_the_cpu_count(monkeypatch):
    import numba

    from sosmc_gym.envs.vector_env import max_num_threads

    monkeypatch.setattr("os.cpu_count", lambda: 3)
    monkeypatch.setattr(numba.config, "NUMBA_NUM_THREADS", 2)
    assert max_num_threads() == 3
    monkeypatch.setattr(numba.config, "NUMBA_NUM_THREADS", 8)
    assert max_num_threads() == 8


# --- a non-finite row in a vector reset ---------------------------------------------------------------------
@pytest.mark.parametrize("key", ["q0", "q_dot0"])
@pytest.mark.parametrize("bad", [np.nan, np.inf])
def test_a_nan_row_in_a_vector_reset_is_named(key, bad):
    from sosmc_gym.envs.residual_vec import RTRobotResidualVectorEnv
    from sosmc_gym.envs.vector_env import RTRobotVectorEnv

    for env in (RTRobotVectorEnv(num_envs=3), RTRobotResidualVectorEnv(num_envs=3)):
        rows = np.zeros((3, 2)) if key == "q_dot0" else np.tile([0.75, 0.0], (3, 1))
        rows[2, 1] = bad
        with pytest.raises(SosmcError, match=rf"{key} row 2 must be finite .*{bad}") as exc:
            env.reset(seed=0, options={key: rows})
        assert "shape" not in str(exc.value)
        with pytest.raises(SosmcError, match=rf"{key} must be 2 finite numbers .*{bad}"):
            env.reset(seed=0, options={key: rows[2]})  # one row for every env
        with pytest.raises(SosmcError, match="shape"):  # a wrong shape is still a shape error
            env.reset(seed=0, options={key: np.zeros((2, 2))})


def test_a_nan_row_of_a_plant_array_is_named():
    from sosmc_gym.envs.vector_env import RTRobotVectorEnv
    from sosmc_gym.sim.params import PlantParams

    P = np.tile(PlantParams().as_array(), (3, 1))
    P[1, 0] = np.nan
    env = RTRobotVectorEnv(num_envs=3)
    with pytest.raises(SosmcError, match=r"options\['plant'\] row 1 must be finite") as exc:
        env.reset(seed=0, options={"plant": P})
    assert "shape" not in str(exc.value)
    with pytest.raises(SosmcError, match=r"^plant row 1 must be finite"):
        RTRobotVectorEnv(num_envs=3, plant=P)


# --- the compile notice names numba's own cache folders -----------------------------------------------------
def _numba_locator_path(kernel) -> str:
    """The cache folder numba's own locator search picks for ``kernel`` now (what a fresh process would use)."""
    from numba.core.caching import CompileResultCacheImpl

    return CompileResultCacheImpl(kernel.py_func).locator.get_cache_path()


@pytest.mark.parametrize("where", ["in_tree", "NUMBA_CACHE_DIR", "read_only_install"])
def test_cache_dir_is_where_numba_caches_the_kernels(where, tmp_path, monkeypatch):
    pytest.importorskip("numba")
    import numba
    from numba.core import caching

    from sosmc_gym import _jit
    from sosmc_gym.controllers.adaptation import clipped_theta_hat_dot_into
    from sosmc_gym.sim.kernel import step_single

    # as this process runs: the cache the imported kernels really use (whatever NUMBA_CACHE_DIR it was started with)
    assert _jit.cache_dir() == step_single._cache.cache_path
    assert _jit.kernel_cache_dirs()[1] == clipped_theta_hat_dot_into._cache.cache_path
    monkeypatch.setattr(numba.config, "CACHE_DIR", "")
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "user-cache"))  # numba's user-wide folder, here
    if where == "NUMBA_CACHE_DIR":
        monkeypatch.setattr(numba.config, "CACHE_DIR", str(tmp_path / "numba-cache"))
    elif where == "read_only_install":  # a site-packages the user cannot write: numba's __pycache__ test fails

        def refuse(self):
            raise PermissionError(13, "read-only", self.get_cache_path())

        monkeypatch.setattr(caching.InTreeCacheLocator, "ensure_cache_path", refuse)
    want = [_numba_locator_path(step_single), _numba_locator_path(clipped_theta_hat_dot_into)]
    assert _jit.kernel_cache_dirs() == want
    assert _jit.cache_dir() == want[0]
    assert _jit.compile_marker().startswith(want[0] + "/")
    if where == "in_tree":
        assert want[0].endswith("/sosmc_gym/sim/__pycache__")
        assert want[1].endswith("/sosmc_gym/controllers/__pycache__")
    elif where == "NUMBA_CACHE_DIR":
        assert all(w.startswith(str(tmp_path / "numba-cache") + "/") for w in want)
    else:
        assert all(w.startswith(str(tmp_path / "user-cache") + "/numba/") for w in want)
    # the notice names those folders (the package's top-level __pycache__ holds no kernel)
    text = _jit.COMPILE_NOTICE.format(dir=" and ".join(_jit.kernel_cache_dirs()))
    assert want[0] in text
    assert want[1] in text


# --- run_episode takes a Context, and names with spaces -----------------------------------------------------
def _reference_spec():
    from sosmc_gym.bench.leaderboard.policies import reference_specs

    return next(s for s in reference_specs() if s.target == "sosmc" and dict(s.kwargs).get("gamma") == 100.0)


def test_run_episode_takes_a_context():
    from sosmc_gym.bench.leaderboard.run import run_episode
    from sosmc_gym.bench.scenarios import Scenario

    ctx = Context.from_alpha(2.0).replace(n_revolutions=1.0)
    spec = _reference_spec()
    got = run_episode(spec, ctx, "my task")
    want = run_episode(spec, Scenario("my task", "a user context", context=ctx, seed=0), "my task")
    assert (got.scenario, got.group, got.error) == ("my task", "my task", "")
    assert got.metrics == want.metrics
    assert got.metrics["rms_r"] is not None
    plain = run_episode(spec, ctx)  # no group: the scenario's name
    assert (plain.scenario, plain.group) == ("context", "context")
    assert plain.metrics == want.metrics
    with pytest.raises(TypeError, match="a Scenario or a Context, got str"):
        run_episode(spec, "nominal", "nominal")


def test_scenario_names_with_spaces_are_written_safely(tmp_path):
    import csv
    import io
    import json

    from sosmc_gym.bench.leaderboard import run_leaderboard
    from sosmc_gym.bench.leaderboard.output import render_csv, render_markdown, write_results
    from sosmc_gym.bench.scenarios import Scenario

    sc = Scenario("my task, 2 revs", "a user context", context=Context.from_alpha(2.0))
    run = run_leaderboard([_reference_spec()], [sc], jobs=1)
    rows = list(csv.DictReader(io.StringIO(render_csv(run.report))))
    assert [r["scenario"] for r in rows] == ["my task, 2 revs"]  # quoted by the CSV writer, read back whole
    assert "my task, 2 revs" in render_markdown(run.report)
    paths = write_results(tmp_path, run.report)
    assert sorted(p.name for p in paths) == ["leaderboard.csv", "leaderboard.json", "leaderboard.md"]
    assert json.loads((tmp_path / "leaderboard.json").read_text())["suite"][0]["name"] == "my task, 2 revs"


# --- a controller without its own estimate starts from the context's ----------------------------------------
def test_evaluate_starts_a_controller_from_the_contexts_estimate():
    ctx = Context.from_alpha(2.0)
    implicit = sg.evaluate(sg.AdaptiveSOSMC(gamma=100.0), context=ctx)
    explicit = sg.evaluate(sg.AdaptiveSOSMC(gamma=100.0, theta_hat0=ctx.theta_hat0), context=ctx)
    assert implicit.rms_r == pytest.approx(4.727e-4, rel=1e-3)  # 472.7 um, not the nominal estimate's 40.8 um
    assert implicit.rms_r == explicit.rms_r  # bit for bit
    assert implicit.rms_phi == explicit.rms_phi
    # the env's context counts the same way as context=
    assert sg.evaluate(sg.AdaptiveSOSMC(gamma=100.0), sg.RTRobotEnv(context=ctx)).rms_r == explicit.rms_r
    # an estimate given explicitly (alpha or theta_hat0) is kept
    nominal = sg.evaluate(sg.AdaptiveSOSMC(gamma=100.0), context=Context())
    assert sg.evaluate(sg.AdaptiveSOSMC(gamma=100.0, alpha=1.0), context=ctx).rms_r != explicit.rms_r
    kept = sg.evaluate(sg.AdaptiveSOSMC(gamma=100.0, theta_hat0=Context().theta_hat0), context=ctx)
    assert kept.rms_r == pytest.approx(4.08e-5, rel=1e-2)
    assert nominal.rms_r == pytest.approx(4.08e-5, rel=1e-2)


@pytest.mark.parametrize("name", ["sosmc", "kelly", "pd"])
def test_every_reference_controller_follows_the_context_unless_given(name):
    ctx = Context.from_alpha(0.5)
    ctrl = sg.make_controller(name)
    assert not ctrl.estimate_given
    got = sg.evaluate(ctrl, context=ctx)
    assert ctrl.theta_hat0 == ctx.theta_hat0
    assert ctrl.alpha == 0.5
    assert not ctrl.estimate_given  # still follows the next context
    want = sg.evaluate(sg.make_controller(name, alpha=0.5, theta_hat0=ctx.theta_hat0), context=ctx)
    assert got.summary() == want.summary()
    back = sg.evaluate(ctrl, context=Context())  # the same controller on the nominal task: the nominal estimate
    assert back.summary() == sg.evaluate(sg.make_controller(name), context=Context()).summary()
    for given in ({"alpha": 1.0}, {"theta_hat0": (15.0, 5.0, 25 / 3)}):
        assert sg.make_controller(name, **given).estimate_given


def test_the_dop853_reference_follows_the_context_too():
    from sosmc_gym.bench.reference_sim import simulate_dop853

    ctx = Context.from_alpha(2.0).replace(n_revolutions=1.0)
    implicit = simulate_dop853(sg.AdaptiveSOSMC(gamma=100.0), context=ctx)
    assert implicit == simulate_dop853(sg.AdaptiveSOSMC(gamma=100.0, theta_hat0=ctx.theta_hat0), context=ctx)
    assert implicit != simulate_dop853(sg.AdaptiveSOSMC(gamma=100.0, alpha=1.0), context=ctx)


# --- check_env and rgb_array frames without pygame ----------------------------------------------------------
#: Gymnasium's checker's one warning for any env that gym.make wrapped (it recommends env.unwrapped).
ALLOWED_WARNINGS = ("is different from the unwrapped version",)


@pytest.fixture
def no_pygame(monkeypatch):
    """A README install: pygame (the render extra) cannot be imported; matplotlib (the plots extra) can."""
    monkeypatch.setitem(sys.modules, "pygame", None)
    for name in [m for m in sys.modules if m.startswith("pygame.")]:
        monkeypatch.delitem(sys.modules, name)


@pytest.mark.parametrize("env_id", sorted(i for i in gym.registry if i.startswith("RTRobot")))
def test_check_env_passes_without_pygame(env_id, no_pygame):
    from gymnasium.utils.env_checker import check_env

    with warnings.catch_warnings(record=True) as rec:
        warnings.simplefilter("always")
        env = gym.make(env_id)
        assert env.metadata["render_modes"] == ["rgb_array"]
        check_env(env)  # the render check builds the env in every declared mode and renders it
        check_env(env.unwrapped)
        shown = gym.make(env_id, render_mode="rgb_array")
        shown.reset(seed=0)
        frame = shown.render()
    assert [str(w.message) for w in rec if not any(a in str(w.message) for a in ALLOWED_WARNINGS)] == []
    assert frame.shape == (480, 640, 3)
    assert frame.dtype == np.uint8


def _near(frame, rc, color, radius=2):
    from sosmc_gym.envs.rendering import COLORS

    r, c = rc
    patch = frame[max(r - radius, 0) : r + radius + 1, max(c - radius, 0) : c + radius + 1]
    return bool(np.any(np.all(patch == np.array(COLORS[color], dtype=np.uint8), axis=-1)))


def test_agg_frames_show_the_robot_and_the_paths_where_the_geometry_says(no_pygame):
    from sosmc_gym.envs.rendering import COLORS, HEADER

    env = sg.RTRobotEnv(render_mode="rgb_array")
    env.reset(seed=0)  # q(0) = q_d(0) = (0.75 m, 0 rad): the arm lies along +x
    first = env.render()
    ren = env._renderer
    assert ren.backend == "agg"
    assert _near(first, ren.pixel(0.75, 0.0), "effector")
    assert _near(first, ren.pixel(0.0, 0.0), "base")
    assert _near(first, ren.pixel(0.45, 0.0), "link")
    assert _near(first, ren.pixel(0.12, 0.022), "guide")
    assert _near(first, ren.pixel(0.5, 0.25), "path")
    assert not _near(first, ren.pixel(0.5, 0.0), "path", radius=4)  # the centre of the circle is empty
    assert np.all(first[HEADER + 5, 5] == np.array(COLORS["background"]))
    assert np.all(first[HEADER // 2, 3] == np.array(COLORS["header"]))
    ctrl = sg.AdaptiveSOSMC(gamma=100.0)
    obs, _ = env.reset(seed=0)
    for _ in range(100):  # half a revolution: the effector is at (0.25, 0) and has passed the top
        obs, *_ = env.step(ctrl.act(obs))
    frame = env.render()
    assert _near(frame, ren.pixel(0.25, 0.0), "effector")
    assert _near(frame, ren.pixel(0.5, 0.25), "trace")
    assert not _near(frame, ren.pixel(0.5, -0.25), "trace", radius=4)  # not travelled yet
    assert not _near(frame, ren.pixel(0.75, 0.0), "effector", radius=4)
    assert np.any(frame[:HEADER] != first[:HEADER])  # the readouts changed
    env._X[0, 0:2] = (1e18, 0.3)  # a diverged run far off screen draws without overflow
    env._hist_x[0, 0:2] = (1e18, 0.3)
    assert env.render().shape == (480, 640, 3)
    env.close()
