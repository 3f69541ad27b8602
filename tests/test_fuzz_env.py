"""Property-based fuzzing of the environments' input boundary (Hypothesis).

``RTRobotEnv`` and the batched env (``gym.make_vec(..., vectorization_mode="vector_entry_point")``,
i.e. ``RTRobotVectorEnv``) are driven with random, mostly malformed input: actions of random dtypes
(float16 ... longdouble, big-endian, ints, bool, complex, str, object), shapes and values (NaN, inf,
huge), reset seeds and options of random types, constructor keywords of random types and values.

Every call must either return a valid result (finite observations in the observation space, a
reward that is not NaN, the same result as an untouched twin env given the same call) or raise a
documented error (:class:`~sosmc_gym.errors.SosmcError`, a ValueError, or TypeError) with a
non-empty message, raised by sosmc_gym's own checks (never a numba TypingError, ZeroDivisionError,
OverflowError, MemoryError, or an error from deep inside numpy). After a rejected call the env is
unchanged: its pickle is byte for byte the one taken before the call, and it keeps stepping exactly
as its twin does. The runs are deterministic (``derandomize=True``) and take a few seconds.

Contexts (issue 30): every feature of every path kind (and the derived and both-joint names), alone at each
of the extremes from -1e300 to 1e300 (0, tiny, huge, NaN, inf, integers too long for a float) and up to three
at once at random values, either validates (and the env then steps without a traceback: finite observations,
no NaN reward) or is refused in one line by a check of sosmc_gym (SosmcError or TypeError).
"""

from __future__ import annotations

import linecache
import math
import pickle
import warnings
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import pytest

import sosmc_gym as sg
from sosmc_gym.errors import SosmcError
from sosmc_gym.sim.trajectories import Circle

hypothesis = pytest.importorskip("hypothesis")
from hypothesis import HealthCheck, given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402

PKG = str(Path(sg.__file__).resolve().parent)
FUZZ = settings(
    max_examples=60,
    deadline=None,
    derandomize=True,
    database=None,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large],
)

# -- strategies ------------------------------------------------------------------
SPECIAL = [0.0, -0.0, 1.0, -1.0, 0.5, -0.3, 2.0, 1e300, -1e300, 5e-324, math.nan, math.inf, -math.inf]
VALUES = st.one_of(st.sampled_from(SPECIAL), st.floats(-3.0, 3.0), st.floats(allow_nan=True, allow_infinity=True))
DTYPES = [
    "float64", "float32", "float16", ">f8", ">f4", "longdouble", "int8", "int64", "uint8", "uint64",
    "bool", "complex128", "U3", "object",
]  # fmt: skip
SHAPES_1 = [(2,), (2,), (2,), (2,), (), (1,), (3,), (1, 2), (2, 1), (2, 2)]


@st.composite
def arrays(draw: Any, shapes: list[tuple[int, ...]], dtypes: list[str] = DTYPES) -> np.ndarray:
    shape = draw(st.sampled_from(shapes))
    dtype = draw(st.sampled_from(dtypes))
    n = int(np.prod(shape))
    base = np.array(draw(st.lists(VALUES, min_size=n, max_size=n)), dtype=np.float64).reshape(shape)
    with np.errstate(all="ignore"):
        return base.astype(dtype)


def junk() -> st.SearchStrategy[Any]:
    """Things that are not numbers or arrays of numbers."""
    return st.one_of(
        st.none(), st.text(max_size=4), st.booleans(), st.just([0.1, None]), st.just({"a": 1}),
        st.just([[0.0], [0.0, 1.0]]), st.just(object()), st.just(1 + 2j),
    )  # fmt: skip


def actions(shapes: list[tuple[int, ...]]) -> st.SearchStrategy[Any]:
    return st.one_of(
        arrays(shapes),
        arrays(shapes),
        arrays(shapes, ["float64", "float32"]),
        st.lists(VALUES, max_size=3),
        VALUES,
        junk(),
        st.just(np.array([np.longdouble("1e400"), -np.longdouble("1e400")], dtype=np.longdouble)),
    )


#: Seeds of every type; lists hold ints only (a None entry draws fresh entropy: the twin would differ).
SEEDS = st.one_of(
    st.none(), st.integers(-3, 2**70), st.floats(allow_nan=True), st.text(max_size=3), st.booleans(),
    st.just(np.int64(3)), st.just(np.uint8(4)), st.lists(st.integers(-2, 9), max_size=4),
    st.just(np.array([1, 2, 3])),
)  # fmt: skip


@st.composite
def plants(draw: Any, n: int) -> Any:
    """A PlantParams, or PlantParams.as_array() rows with one entry replaced (often invalid), or junk."""
    kind = draw(st.sampled_from(["params", "row", "rows", "junk"]))
    if kind == "params":
        return sg.PlantParams(theta1=draw(st.floats(12.0, 20.0)), rigid=draw(st.booleans()))
    if kind == "junk":
        return draw(st.one_of(junk(), st.lists(st.just(sg.PlantParams()), max_size=4)))
    P = np.array([sg.PlantParams().as_array()] * (n if kind == "rows" else 1))
    P[draw(st.integers(0, len(P) - 1)), draw(st.integers(0, 8))] = draw(VALUES)
    return P if kind == "rows" else P[0]


def options(n: int, keys: list[str]) -> st.SearchStrategy[Any]:
    values = st.one_of(
        arrays([(2,), (2,), (n, 2), (3,), (n,), ()], ["float64", "float32", "int64", "bool", "U3", "complex128"]),
        plants(n),
        VALUES,
        junk(),
        st.lists(VALUES, max_size=3),
    )
    key = st.one_of(st.sampled_from([*keys, "bogus"]), st.integers(0, 3))
    return st.one_of(st.none(), st.dictionaries(key, values, max_size=3), junk(), st.lists(st.integers(), max_size=2))


# -- the contract ------------------------------------------------------------------
def _assert_documented(exc: BaseException) -> None:
    """A documented error with a message, raised by one of sosmc_gym's own checks."""
    assert isinstance(exc, (SosmcError, ValueError, TypeError)), f"{type(exc).__module__}.{type(exc).__name__}: {exc}"
    assert not type(exc).__module__.startswith("numba"), repr(exc)
    assert str(exc).strip(), f"empty message: {exc!r}"
    tb = exc.__traceback__
    while tb is not None and tb.tb_next is not None:
        tb = tb.tb_next
    assert tb is not None
    origin, line = tb.tb_frame.f_code.co_filename, linecache.getline(tb.tb_frame.f_code.co_filename, tb.tb_lineno)
    # a deliberate check: a raise statement of sosmc_gym (not "'>' not supported" from an operator in it)
    assert origin.startswith(PKG), f"{type(exc).__name__} raised in {origin}, not by a sosmc_gym check: {exc}"
    assert line.strip().startswith("raise"), (
        f"{type(exc).__name__} from {origin}:{tb.tb_lineno} {line.strip()!r}: {exc}"
    )


def _call(fn: Any, *args: Any, **kwargs: Any) -> tuple[bool, Any]:
    """(True, result) or (False, exception) for a documented rejection; anything else fails the test."""
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", message=r".*step\(\) called after the episode ended")
        try:
            return True, fn(*args, **kwargs)
        except (ValueError, TypeError) as exc:
            _assert_documented(exc)
            return False, exc


def _assert_valid_obs(obs: Any, space: gym.spaces.Box) -> None:
    assert isinstance(obs, np.ndarray)
    assert obs.dtype == np.float32
    assert obs.shape == space.shape
    assert np.all(np.isfinite(obs))
    assert space.contains(obs)


def _assert_same(a: Any, b: Any) -> None:
    """Results of the env and of its twin for the same call: equal (NaN == NaN)."""
    if isinstance(a, dict):
        assert a.keys() == b.keys()
        for key in a:
            _assert_same(a[key], b[key])
    elif isinstance(a, (tuple, list)):
        assert len(a) == len(b)
        for x, y in zip(a, b, strict=True):
            _assert_same(x, y)
    elif isinstance(a, np.ndarray) and a.dtype != object:
        np.testing.assert_array_equal(a, b)
    elif isinstance(a, np.ndarray):
        assert len(a) == len(b)
        for x, y in zip(a, b, strict=True):
            _assert_same(x, y)
    elif isinstance(a, float) and math.isnan(a):
        assert isinstance(b, float)
        assert math.isnan(b)
    else:
        assert a == b


def _drive(env: Any, twin: Any, ops: list[tuple[str, Any, Any]], step_check: Any) -> None:
    """Apply each op to ``env``; a rejected one must leave it unchanged, an accepted one is repeated on ``twin``."""
    for op, x, y in ops:
        before = pickle.dumps(env)
        fn, twin_fn = (env.step, twin.step) if op == "step" else (env.reset, twin.reset)
        args, kwargs = ((x,), {}) if op == "step" else ((), {"seed": x, "options": y})
        ok, out = _call(fn, *args, **kwargs)
        if not ok:
            assert pickle.dumps(env) == before, f"rejected {op}({x!r}, {y!r}) changed the env"
            continue
        ok_twin, out_twin = _call(twin_fn, *args, **kwargs)
        assert ok_twin, f"the twin refused what the env accepted: {out_twin!r}"
        _assert_same(out, out_twin)
        step_check(op, out)
    # the env and its twin are still in lockstep
    a = np.zeros(env.action_space.shape)
    for _ in range(3):
        _assert_same(_call(env.step, a), _call(twin.step, a))


def _scalar_check(op: str, out: Any) -> None:
    obs = out[0]
    _assert_valid_obs(obs, sg.RTRobotEnv().observation_space)
    if op == "step":
        _, reward, terminated, truncated, info = out
        assert isinstance(reward, float)
        assert not math.isnan(reward)
        assert type(terminated) is bool
        assert type(truncated) is bool
        assert isinstance(info, dict)


def _op(n: int, action_shapes: list[tuple[int, ...]], keys: list[str]) -> st.SearchStrategy[Any]:
    step = st.tuples(st.just("step"), actions(action_shapes), st.none())
    reset = st.tuples(st.just("reset"), SEEDS, options(n, keys))
    return st.one_of(step, step, step, reset)


# -- the fuzz tests ------------------------------------------------------------------
@FUZZ
@given(
    noise=st.booleans(),
    n_revolutions=st.sampled_from([0.02, 0.05, 2.0]),
    ops=st.lists(_op(1, SHAPES_1, ["plant", "q0", "q_dot0"]), min_size=1, max_size=12),
)
def test_scalar_env_survives_malformed_calls(noise: bool, n_revolutions: float, ops: list) -> None:
    kw = {"n_revolutions": n_revolutions, "noise_std": (1e-4, 1e-4, 1e-3, 1e-3) if noise else (0.0,) * 4}
    env, twin = sg.RTRobotEnv(**kw), sg.RTRobotEnv(**kw)
    env.reset(seed=1)
    twin.reset(seed=1)
    _drive(env, twin, ops, _scalar_check)


@FUZZ
@given(
    n=st.integers(1, 3),
    mode=st.sampled_from(["NextStep", "SameStep"]),
    noise=st.booleans(),
    data=st.data(),
)
def test_batched_env_survives_malformed_calls(n: int, mode: str, noise: bool, data: Any) -> None:
    kw = {
        "num_envs": n, "vectorization_mode": "vector_entry_point", "n_revolutions": 0.05,
        "noise_std": (1e-4, 1e-4, 1e-3, 1e-3) if noise else (0.0,) * 4, "autoreset_mode": mode,
    }  # fmt: skip
    env, twin = gym.make_vec("RTRobot-v0", **kw), gym.make_vec("RTRobot-v0", **kw)
    env.reset(seed=1)
    twin.reset(seed=1)
    shapes = [(n, 2)] * 5 + [(2,), (n,), (n + 1, 2), (n, 3), (), (1, n, 2)]
    ops = data.draw(st.lists(_op(n, shapes, ["plant", "q0", "q_dot0", "reset_mask"]), min_size=1, max_size=10))

    def check(op: str, out: Any) -> None:
        _assert_valid_obs(out[0], env.observation_space)
        if op == "step":
            reward, terminated, truncated = out[1:4]
            assert reward.shape == (n,)
            assert not np.any(np.isnan(reward))
            assert terminated.dtype == truncated.dtype == np.bool_

    _drive(env, twin, ops, check)


#: Constructor keywords: a valid value, and bad ones (wrong type, out of range, absurd).
CONSTRUCTOR_KWARGS: dict[str, tuple[st.SearchStrategy[Any], st.SearchStrategy[Any]]] = {
    "plant": (st.sampled_from([None, sg.PlantParams(rigid=True), sg.PlantParams(theta1=20.0)]), junk()),
    "rigid": (
        st.sampled_from([None, True, False, np.bool_(True)]),
        st.one_of(st.integers(0, 1), st.text(max_size=3), st.just(np.array([True]))),
    ),
    "trajectory": (
        st.sampled_from(["circle", "fast_circle", "figure_eight", Circle(radius=0.2)]),
        st.one_of(st.just("spiral"), junk()),
    ),
    "n_revolutions": (
        st.sampled_from([0.5, 1, 2.0, 3.0, np.float32(1.0)]),
        st.one_of(st.sampled_from([0.001, 0.0, -1.0, 1e7, 1e12, 1e308, math.nan, math.inf, 5001.0]), junk()),
    ),
    "Ts": (
        st.sampled_from([0.01, 0.005, 0.02, 0.004]),
        st.one_of(st.sampled_from([0.003, 0.0, -0.01, 1e-300, 5e-324, 2.0, 3.0, math.nan, math.inf]), junk()),
    ),
    "u_max": (
        st.sampled_from([(250.0, 1000.0), 10.0, (1e12, 1e12), np.array([5.0, 7.0])]),
        st.one_of(VALUES, st.tuples(VALUES, VALUES), st.lists(VALUES, max_size=3), junk()),
    ),
    "noise_std": (
        st.sampled_from([(0.0,) * 4, (1e-4, 1e-4, 1e-3, 1e-3), (1.0, 1.0, 1.0, 1.0), [0, 0, 0, 0]]),
        st.one_of(st.tuples(VALUES, VALUES, VALUES, VALUES), st.lists(VALUES, max_size=5), junk()),
    ),
    "quantization": (
        st.sampled_from([(0.0, 0.0), (1e-3, 1e-3), (1e-300, 1e-300), (1e300, 1.0)]),
        st.one_of(st.tuples(VALUES, VALUES), arrays([(2,), (3,)]), junk()),
    ),
    "rtol": (
        st.sampled_from([1e-3, 5e-5, 1e-10, 1e-300, 1e300]),
        st.one_of(st.sampled_from([0.0, -1.0, math.nan, math.inf]), junk()),
    ),
    "atol": (
        st.sampled_from([1e-8, 1e-3, 1e-300, 1e300]),
        st.one_of(st.sampled_from([0.0, -1.0, math.inf]), junk()),
    ),
    "reward_length_scale": (
        st.sampled_from([1e-4, 1.0, 1e-150, 1e150]),
        st.one_of(st.sampled_from([1e-200, 1e-160, 0.0, 1e300, math.nan]), junk()),
    ),
    "reward_clip": (
        st.sampled_from([None, 1.0, 50.0, 1e300]),
        st.one_of(st.sampled_from([0.0, -1.0, math.nan, math.inf]), junk().filter(lambda v: v is not None)),
    ),
    "control_cost_weight": (
        st.sampled_from([0.0, 0.3, 1e300]),
        st.one_of(st.sampled_from([-1.0, math.nan, math.inf]), junk()),
    ),
    "render_mode": (st.sampled_from([None, "rgb_array"]), st.one_of(st.just("ascii"), st.integers())),
}


@st.composite
def constructor_kwargs(draw: Any, batched: bool) -> dict[str, Any]:
    """Some keywords with valid values and 0 to 2 of them bad."""
    names = sorted(CONSTRUCTOR_KWARGS)
    if batched:
        names.remove("render_mode")  # the batched env has no renderer (render_mode must be None)
    chosen = draw(st.lists(st.sampled_from(names), unique=True, max_size=5))
    n_bad = draw(st.integers(0, min(2, len(chosen))))
    return {
        name: draw(CONSTRUCTOR_KWARGS[name][1] if i < n_bad else CONSTRUCTOR_KWARGS[name][0])
        for i, name in enumerate(chosen)
    }


@FUZZ
@given(batched=st.booleans(), data=st.data())
def test_constructors_reject_bad_keywords_cleanly(batched: bool, data: Any) -> None:
    kwargs = data.draw(constructor_kwargs(batched))
    if batched:
        ok, env = _call(gym.make_vec, "RTRobot-v0", num_envs=2, vectorization_mode="vector_entry_point", **kwargs)
    else:
        ok, env = _call(sg.RTRobotEnv, **kwargs)
    if not ok:
        return
    ok, out = _call(env.reset, seed=0)
    assert ok, out
    _assert_valid_obs(out[0], env.observation_space)
    a = np.full(env.action_space.shape, 0.3)
    for _ in range(3):
        ok, out = _call(env.step, a)
        assert ok, out
        _assert_valid_obs(out[0], env.observation_space)
        assert not np.any(np.isnan(out[1]))


# -- every context feature at any value (issue 30) ------------------------------------------------------
#: From -1e300 to 1e300: 0, tiny, huge, around the ranges' edges, NaN, inf, integers too long for a float.
FEATURE_EXTREMES = [0.0, -0.0, 5e-324, -5e-324, 1e-300, -1e-300, 1e-9, 1e-6, 1e-3, 0.5, -0.5, 1.0, -1.0, 2.0, 100.0,
                    -100.0, 1e3, 1e4, -1e4, 1e6, 1e12, 1e13, 1e154, -1e154, 1e300, -1e300, math.nan, math.inf,
                    -math.inf, 3, -2, 10**400]  # fmt: skip


def _all_feature_names() -> list[tuple[str, str]]:
    from sosmc_gym.sim.context import DERIVED_FEATURES, PATH_KINDS, feature_names

    # every feature on the circle; the other kinds' own path features on their kind (the rest is shared)
    names = [(kind, n) for kind in PATH_KINDS for n in feature_names(kind)
             if n != "path.kind" and (kind == "circle" or n.startswith("path."))]  # fmt: skip
    return names + [("circle", n) for n in DERIVED_FEATURES] + [("circle", "motor.tau_e"), ("circle", "friction.F_v")]


ALL_FEATURES = _all_feature_names()


def _context_or_error(kind: str, features: dict[str, Any]) -> Any:
    """The context, or None after checking the refusal is one documented line raised by a check."""
    from sosmc_gym.sim.context import Context

    ok, out = _call(Context().replace, **{"path.kind": kind, **features})
    if not ok:
        assert "\n" not in str(out), str(out)
        return None
    return out


def _simulate(ctx: Any, steps: int = 5) -> None:
    """A few steps of the scalar env on ``ctx``: finite observations in the space, rewards that are not NaN."""
    env = sg.RTRobotEnv(context=ctx)
    obs, _ = env.reset(seed=0)
    _assert_valid_obs(obs, env.observation_space)
    for _ in range(min(steps, ctx.n_steps)):
        obs, reward, terminated, truncated, _ = env.step(np.array([0.5, -0.5]))
        _assert_valid_obs(obs, env.observation_space)
        assert not math.isnan(reward)
        if terminated or truncated:
            break


def test_every_context_feature_at_every_extreme_validates_or_is_refused_in_one_line() -> None:
    """Each feature of every path kind (and the derived and both-joint names) at each extreme, alone."""
    accepted = 0
    for kind, name in ALL_FEATURES:
        for value in FEATURE_EXTREMES:
            ctx = _context_or_error(kind, {name: value})
            if ctx is None:
                continue
            accepted += 1
            assert ctx.n_steps <= 10**6
            if abs(value) >= 1e13 and name not in ("n_revolutions",):  # beyond every range but the episode's
                pytest.fail(f"{name}={value!r} was accepted")
            if ctx.n_steps <= 2000:
                _simulate(ctx)
    assert accepted > 200  # the in-range values are accepted (the test is not vacuous)


@FUZZ
@given(
    kind=st.sampled_from(["circle", "figure_eight", "lissajous"]),
    data=st.data(),
)
def test_random_contexts_validate_and_simulate_or_are_refused_cleanly(kind: str, data: Any) -> None:
    """Up to three features at once, each anywhere from -1e300 to 1e300 (or NaN, inf, ...)."""
    names = [n for k, n in ALL_FEATURES if k in ("circle", kind) and (k == kind or not n.startswith("path."))]
    chosen = data.draw(st.lists(st.sampled_from(names), min_size=1, max_size=3, unique=True))
    value = st.one_of(st.sampled_from(FEATURE_EXTREMES), st.floats(-1e300, 1e300), st.floats(-3.0, 3.0),
                      st.floats(allow_nan=True, allow_infinity=True))  # fmt: skip
    features = {n: data.draw(value) for n in chosen}
    clash = [n for n in chosen if n.startswith(("motor.", "friction."))]
    if clash:  # a both-joint name with one of its joints is a documented conflict: keep the draw simple
        features = {n: v for n, v in features.items() if n in clash or not n.startswith(("motor_", "friction_"))}
    ctx = _context_or_error(kind, features)
    if ctx is not None and ctx.n_steps <= 2000:
        _simulate(ctx, steps=20)
