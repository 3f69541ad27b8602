"""The versioned scenario suite of the leaderboard.

Every scenario is a frozen, named, documented :class:`~sosmc_gym.sim.context.Context` (the whole
task: plant, motors, friction, disturbance, sensor, delay, actuator limit, sample time, initial
offset, the controllers' initial estimate ``theta_hat(0)``, path and episode length) plus the seed
of ``env.reset``, so one (policy, scenario) pair always gives the same result to the digit.

>>> from sosmc_gym.bench.scenarios import get_scenario
>>> round(get_scenario("payload").plant.theta1, 12)  # theta1 + payload = 15.51 + 3.0 kg
18.51
>>> get_scenario("alpha_2").context.theta_hat0
(30.0, 10.0, 16.666666666666668)

The suite (:data:`SCENARIOS`, version :data:`SUITE_VERSION`):

==================  ==============================================================================
name                what differs from the paper's benchmark (SPEC sections 1 to 5)
==================  ==============================================================================
nominal             nothing: Table 2 plant with motors, circle of 2 s, ``alpha = 1``
alpha_0.5           initial estimate ``theta_hat(0) = 0.5 * [15, 5, 25/3]``
alpha_2             initial estimate ``theta_hat(0) = 2 * [15, 5, 25/3]``
slow_electrics      ``tau_e x 4`` = 10 ms (``L`` changed only)
strong_back_emf     ``tau_m x 0.5`` = 4.41 ms (``k_m`` changed only)
payload             a 3 kg point payload at the end effector: ``theta1 + 3 kg``
noisy_sensors       Gaussian noise and encoder quantization on the measurements (see below)
fast_circle         the same circle, one revolution per 1.5 s instead of 2 s
figure_eight        :func:`~sosmc_gym.sim.trajectories.FigureEight` (width 0.1 m, height 0.25 m, 2 s)
randomized          8 seeded plant draws (theta, tau_e, tau_m); mean and worst case reported
==================  ==============================================================================

A point mass ``m`` at the end effector (radius ``r``) adds ``m`` to ``theta1`` and nothing
to ``theta2``/``theta3``: its kinetic energy ``m (r_dot^2 + r^2 phi_dot^2) / 2`` has exactly
the structure of the ``theta1`` terms of eq. 4 (the context's ``payload`` feature). The
controllers keep their nominal model.

The noisy-sensor scenario models a 1e-5 m / 1e-5 rad encoder (about 630 000 counts per
revolution): positions are quantized to 1e-5 m and 1e-5 rad after Gaussian noise of
std 1e-5 m and 1e-5 rad; velocities get Gaussian noise of std 1e-3 m/s and 1e-3 rad/s,
one encoder count per sample at 100 Hz (what a differentiated encoder resolves). The noise
is drawn from the env's generator, seeded by ``env.reset(seed=scenario.seed)``.

The faster circle uses 1.5 s per revolution: at 1 s the adaptive SOSMC of Table 1
diverges at t = 1.39 s (its radial force saturates at the 250 N actuator limit; without the
limit it does not diverge), and the score needs a reference run that does not diverge.

A scenario of your own is any context: ``Scenario("mine", "what differs", context)``, or a
context file (the JSON of :meth:`~sosmc_gym.sim.context.Context.to_json`) read by
:func:`scenario_from_file` (``sosmc-gym leaderboard --context FILE``).

Changing any scenario, adding or removing one changes :data:`SUITE_VERSION`; results of
different suite versions are not comparable.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field, is_dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import SosmcError, check_positive
from ..sim.context import (
    MAX_CONTEXT_FILE_BYTES,
    CirclePath,
    Context,
    CustomPath,
    FigureEightPath,
    Sensor,
    read_context_file,
)
from ..sim.params import PlantParams
from ..sim.trajectories import TRAJECTORIES, CartesianPath

#: Version of the scenario suite. Bump it whenever a scenario changes (results of
#: different versions are not comparable).
SUITE_VERSION = "1.0"

#: Sample time of every scenario of the suite (the env's default) [s].
ENV_TS = 0.01

#: Seed of ``env.reset`` in every fixed scenario.
DEFAULT_SEED = 0

#: The noisy-sensor scenario's measurement noise std on (r, phi, r_dot, phi_dot) [m, rad, m/s, rad/s].
SENSOR_NOISE_STD = (1e-5, 1e-5, 1e-3, 1e-3)
#: The noisy-sensor scenario's encoder resolution on (r, phi) [m, rad].
ENCODER_RESOLUTION = (1e-5, 1e-5)

#: The keywords of :class:`Scenario` before contexts; each is folded into the scenario's context.
LEGACY_KEYWORDS = ("plant", "trajectory", "n_revolutions", "noise_std", "quantization", "alpha")

#: Largest context file :func:`scenario_from_file` reads [bytes] (a context is about 1.3 kB of JSON).


def _check_name(name: object) -> None:
    # spaces are fine (the names go into JSON, CSV and Markdown cells, never into file names); a line break or
    # another control character would break the one-line tables and messages
    if not isinstance(name, str) or not name.strip() or not name.isprintable():
        raise SosmcError(f"scenario name must be a non-empty printable string (spaces allowed), got {name!r}")


def _check_seed(name: str, seed: object) -> int:
    if isinstance(seed, (bool, np.bool_)) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise SosmcError(f"scenario {name!r}: seed must be an integer >= 0, got {seed!r}")
    return int(seed)


def _fold_legacy(name: str, kw: dict[str, Any]) -> Context:
    """The context of :class:`Scenario`'s legacy keywords (None: the default), validated as before contexts."""
    plant, trajectory, alpha = kw["plant"], kw["trajectory"], kw["alpha"]
    if plant is not None:
        if not isinstance(plant, PlantParams):
            raise SosmcError(f"scenario {name!r}: plant must be a PlantParams, got {type(plant).__name__}")
        if plant.rigid:
            raise SosmcError(
                f"scenario {name!r}: plant.rigid=True is not part of a task (a Context has no rigid flag; the "
                "rigid plant is a simulation option, RTRobotEnv(rigid=True)): give the plant with rigid=False"
            )
    if isinstance(trajectory, str):
        if trajectory not in TRAJECTORIES:
            raise SosmcError(
                f"scenario {name!r}: unknown trajectory {trajectory!r}. Available: {sorted(TRAJECTORIES)}"
            )
    elif trajectory is not None and not isinstance(trajectory, CartesianPath):
        raise SosmcError(
            f"scenario {name!r}: trajectory must be a name or a CartesianPath, got {type(trajectory).__name__}"
        )
    if kw["n_revolutions"] is not None:
        check_positive("n_revolutions", kw["n_revolutions"], "revolutions")
    if alpha is not None:
        check_positive("alpha", alpha, "1")
    for key, n, unit in (("noise_std", 4, "m, rad, m/s, rad/s"), ("quantization", 2, "m, rad")):
        value = kw[key]
        if value is None:
            continue
        try:
            vals = tuple(float(v) for v in value)
        except (TypeError, ValueError):
            vals = ()
        if len(vals) != n or not all(math.isfinite(v) and v >= 0 for v in vals):
            raise SosmcError(f"scenario {name!r}: {key} must be {n} finite values >= 0 [{unit}], got {value!r}")
    try:
        ctx = Context.from_env_kwargs(
            plant=plant, trajectory=trajectory, n_revolutions=kw["n_revolutions"], noise_std=kw["noise_std"],
            quantization=kw["quantization"],
        )  # fmt: skip
        return ctx if alpha is None else ctx.with_alpha(alpha)
    except SosmcError as exc:
        raise SosmcError(f"scenario {name!r}: {exc}") from exc


@dataclass(frozen=True, init=False)
class Scenario:
    """One fixed tracking task: a name, a :class:`~sosmc_gym.sim.context.Context` and the seed of ``env.reset``.

    Parameters
    ----------
    name : str
        Unique identifier (used on the command line and in the result files); printable, spaces allowed.
    description : str
        One sentence saying what differs from the nominal benchmark.
    context : Context, optional
        The whole task (default ``Context()``, the paper's benchmark). Everything the environment
        simulates comes from it, and the model-based policies of the leaderboard start from its
        ``theta_hat0``.
    seed : int
        Seed of ``env.reset`` (drives the measurement noise), >= 0; keyword only.
    plant, trajectory, n_revolutions, noise_std, quantization, alpha : optional, keyword only
        The keywords of the scenarios before contexts (a :class:`~sosmc_gym.sim.params.PlantParams`
        with ``rigid=False``; a name of :data:`~sosmc_gym.sim.trajectories.TRAJECTORIES` or a path
        object; revolutions; ``(r, phi, r_dot, phi_dot)`` std [m, rad, m/s, rad/s]; ``(r, phi)``
        resolution [m, rad]; ``theta_hat(0) = alpha * [15, 5, 25/3]`` [1]). They are folded into
        the context (:meth:`Context.from_env_kwargs <sosmc_gym.sim.context.Context.from_env_kwargs>`,
        :meth:`~sosmc_gym.sim.context.Context.with_alpha`), so ``Scenario("x", "d", alpha=2.0) ==
        Scenario("x", "d", Context.from_alpha(2.0))``.

    Raises
    ------
    SosmcError
        A bad name, description, seed or legacy keyword; ``context`` together with a legacy keyword
        (the message names them); a legacy combination that is not a valid context.
    TypeError
        ``context`` is not a Context.

    Notes
    -----
    The read-only properties :attr:`plant`, :attr:`alpha`, :attr:`theta_hat0`, :attr:`trajectory`,
    :attr:`n_revolutions`, :attr:`noise_std` and :attr:`quantization` are derived from the context.
    """

    name: str
    description: str
    context: Context
    seed: int

    def __init__(
        self,
        name: str,
        description: str,
        context: Context | None = None,
        *,
        seed: int = DEFAULT_SEED,
        plant: PlantParams | None = None,
        trajectory: str | CartesianPath | None = None,
        n_revolutions: float | None = None,
        noise_std: tuple[float, float, float, float] | None = None,
        quantization: tuple[float, float] | None = None,
        alpha: float | None = None,
    ) -> None:
        _check_name(name)
        if not isinstance(description, str) or not description.strip():
            raise SosmcError(f"scenario {name!r} needs a description")
        legacy = {"plant": plant, "trajectory": trajectory, "n_revolutions": n_revolutions, "noise_std": noise_std,
                  "quantization": quantization, "alpha": alpha}  # fmt: skip
        given = [k for k in LEGACY_KEYWORDS if legacy[k] is not None]
        if context is not None:
            if not isinstance(context, Context):
                raise TypeError(
                    f"scenario {name!r}: context must be a Context, got {type(context).__name__}"
                    + (" (give a PlantParams as plant=...)" if isinstance(context, PlantParams) else "")
                )
            if given:
                raise SosmcError(
                    f"scenario {name!r}: give the task either as context= or as the keywords "
                    f"{', '.join(k + '=' for k in LEGACY_KEYWORDS)} (folded into a context), not both: "
                    f"got context= and {', '.join(k + '=' for k in given)}"
                )
        else:
            context = _fold_legacy(name, legacy) if given else Context()
        object.__setattr__(self, "name", name)
        object.__setattr__(self, "description", description)
        object.__setattr__(self, "context", context)
        object.__setattr__(self, "seed", _check_seed(name, seed))

    # ---- read-only views of the context ------------------------------------------------------

    @property
    def plant(self) -> PlantParams:
        """The simulated plant as a :class:`~sosmc_gym.sim.params.PlantParams` (``theta1 + payload``).

        Raises :class:`~sosmc_gym.errors.SosmcError` if the context's two motors differ (PlantParams
        has one motor type); friction and disturbance are not part of it.
        """
        return self.context.to_plant_params()

    @property
    def alpha(self) -> float | None:
        """Initial-estimate scale: ``theta_hat0 / [15, 5, 25/3]`` if that is one number [1], else None."""
        return self.context.alpha

    @property
    def theta_hat0(self) -> tuple[float, float, float]:
        """The model-based policies' initial estimate ``theta_hat(0)`` [kg, kg m, kg m^2]."""
        return self.context.theta_hat0

    @property
    def trajectory(self) -> CartesianPath:
        """The desired path object."""
        return self.context.trajectory()

    @property
    def n_revolutions(self) -> float:
        """Episode length in revolutions of the path; the metric is the last revolution."""
        return self.context.n_revolutions

    @property
    def noise_std(self) -> tuple[float, float, float, float]:
        """Measurement noise std on ``r, phi, r_dot, phi_dot`` [m, rad, m/s, rad/s]."""
        return self.context.noise_std

    @property
    def quantization(self) -> tuple[float, float]:
        """Encoder resolution of ``r, phi`` [m, rad]; 0 disables it."""
        return self.context.quantization

    @property
    def seeds(self) -> tuple[int, ...]:
        """The seeds of this scenario's episodes (one episode: ``(seed,)``)."""
        return (self.seed,)

    # ---- environment ---------------------------------------------------------------------------

    def env_kwargs(self) -> dict[str, Any]:
        """Keyword arguments of :class:`~sosmc_gym.RTRobotEnv` for this scenario: ``{"context": context}``."""
        return {"context": self.context}

    def make_env(self) -> Any:
        """A fresh :class:`~sosmc_gym.RTRobotEnv` for this scenario (reset it with ``seed=self.seed``)."""
        from ..envs.env import RTRobotEnv

        return RTRobotEnv(**self.env_kwargs())

    def path(self) -> CartesianPath:
        """The desired path object."""
        return self.context.trajectory()

    def max_rms(self) -> float:
        """The largest RMS [m] a run that did not diverge can have on this scenario.

        Not diverged means ``|r_d - r| <= 0.25 m`` and ``|phi_d - phi| <= 1 rad`` at every
        sample (SPEC section 5), so ``rms_r <= 0.25`` and ``rms_phi <= max r_d * 1 rad``;
        the root-sum-square is at most ``hypot(0.25, max r_d)``, ``max r_d`` over the context's
        samples ``k Ts``, ``k = 0 .. n_steps``. The leaderboard scores a diverged run with this
        bound: it is worse than any run that did not diverge.
        """
        ctx = self.context
        q_d, _, _ = ctx.trajectory().polar(np.arange(ctx.n_steps + 1) * ctx.Ts)
        return float(math.hypot(0.25, float(np.max(q_d[0])) * 1.0))

    def to_dict(self) -> dict[str, Any]:
        """The resolved configuration, JSON-friendly (for result provenance).

        ``context`` is :meth:`Context.to_dict <sosmc_gym.sim.context.Context.to_dict>` (None for a
        custom path object, which has no JSON form); ``plant`` is None if the motors differ. The
        other keys (``trajectory``, ``n_revolutions``, ``noise_std``, ``quantization``, ``alpha``:
        None unless ``theta_hat0`` is a multiple of the nominal, ``theta_hat0``) are views of it.
        """
        ctx = self.context
        traj = ctx.trajectory()
        try:
            plant: dict[str, Any] | None = ctx.to_plant_params().to_dict()
        except SosmcError:
            plant = None
        return {
            "name": self.name,
            "description": self.description,
            "context": None if isinstance(ctx.path, CustomPath) else ctx.to_dict(),
            "plant": plant,
            "trajectory": {"type": type(traj).__name__, **_plain(traj)},
            "n_revolutions": ctx.n_revolutions,
            "noise_std": list(ctx.noise_std),
            "quantization": list(ctx.quantization),
            "alpha": ctx.alpha,
            "theta_hat0": list(ctx.theta_hat0),
            "seed": self.seed,
        }


def _plain(obj: Any) -> dict[str, Any]:
    return asdict(obj) if is_dataclass(obj) else dict(vars(obj))


def scenario_from_file(path: str | Path, seed: int = DEFAULT_SEED) -> Scenario:
    """A scenario from a context file, named after the file's stem (``my_task.json`` -> ``"my_task"``,
    ``my task.json`` -> ``"my task"``).

    Parameters
    ----------
    path : str or Path
        A JSON document of :meth:`Context.to_json <sosmc_gym.sim.context.Context.to_json>` (every feature
        of its path kind and ``context_version``), at most :data:`MAX_CONTEXT_FILE_BYTES`. It is only
        parsed as JSON, never executed or unpickled.
    seed : int
        Seed of ``env.reset``.

    Raises
    ------
    SosmcError
        One line naming the file and the problem: it cannot be read, is not UTF-8 JSON, is not a valid
        context (the feature, the value and the valid range), or its stem is empty (or only whitespace) or not
        printable (a line break).
    """
    p = Path(path)
    where = f"context file {str(p)!r}"
    ctx = read_context_file(p)
    name = p.stem  # spaces are fine, as in a scenario's name
    if not name.strip() or not name.isprintable():
        raise SosmcError(f"{where}: the scenario is named after the file's stem {name!r}, which must not be empty "
                         "and must be printable")  # fmt: skip
    return Scenario(name, f"user context from {p.name}", ctx, seed=seed)


@dataclass(frozen=True)
class RandomizedScenario:
    """A domain-randomized set of seeded plant draws around a base scenario's context.

    Draw ``i`` multiplies each of ``theta1, theta2, theta3`` of the base context by an independent
    factor drawn uniformly from ``theta_scale`` (the ``payload`` stays as it is), and sets each
    motor's ``tau_e`` and ``tau_m`` to the base values times log-uniform factors from
    ``tau_e_scale`` and ``tau_m_scale`` (one factor of each for both motors; ``L`` and ``k_m``
    changed only, SPEC section 1). The draws come from ``numpy.random.default_rng(seed)`` in
    that order, so they are fixed by ``seed``. Each draw is a :class:`Scenario` named
    ``"<name>/<i>"``, with the base context so changed and the ``env.reset`` seed ``seed + i``.
    The leaderboard reports the mean and the worst case over the draws.

    Parameters
    ----------
    name : str
        Identifier of the set.
    description : str
        One sentence describing the set.
    n_draws : int
        Number of plant draws, >= 1.
    seed : int
        Seed of the plant draws.
    theta_scale : tuple of float
        ``(low, high)`` of the uniform factor on each theta [1].
    tau_e_scale, tau_m_scale : tuple of float
        ``(low, high)`` of the log-uniform factors on ``tau_e`` and ``tau_m`` [1].
    base : Scenario
        Everything else (path, sensors, ``theta_hat0``, ...) comes from this scenario's context.
    """

    name: str
    description: str
    n_draws: int = 8
    seed: int = 2024
    theta_scale: tuple[float, float] = (0.8, 1.25)
    tau_e_scale: tuple[float, float] = (0.5, 2.0)
    tau_m_scale: tuple[float, float] = (0.5, 2.0)
    base: Scenario = field(default_factory=lambda: Scenario("base", "the nominal benchmark"))

    def __post_init__(self) -> None:
        _check_name(self.name)
        if isinstance(self.n_draws, bool) or not isinstance(self.n_draws, int) or self.n_draws < 1:
            raise SosmcError(f"scenario {self.name!r}: n_draws must be an integer >= 1, got {self.n_draws!r}")
        if isinstance(self.seed, bool) or not isinstance(self.seed, int) or self.seed < 0:
            raise SosmcError(f"scenario {self.name!r}: seed must be an integer >= 0, got {self.seed!r}")
        for label in ("theta_scale", "tau_e_scale", "tau_m_scale"):
            lo, hi = (float(v) for v in getattr(self, label))
            if not (math.isfinite(lo) and math.isfinite(hi) and 0 < lo <= hi):
                raise SosmcError(
                    f"scenario {self.name!r}: {label} must be (low, high) with 0 < low <= high, "
                    f"got {getattr(self, label)!r}"
                )
        if not isinstance(self.base, Scenario):
            raise SosmcError(f"scenario {self.name!r}: base must be a Scenario, got {type(self.base).__name__}")

    @property
    def seeds(self) -> tuple[int, ...]:
        """The ``env.reset`` seeds of the draws."""
        return tuple(self.seed + i for i in range(self.n_draws))

    def draws(self) -> tuple[Scenario, ...]:
        """The plant draws, each a :class:`Scenario` named ``"<name>/<i>"``.

        Raises
        ------
        SosmcError
            If a draw is not a valid context (e.g. a non-physical inertia on the base's path), naming it.
        """
        rng = np.random.default_rng(self.seed)
        base = self.base.context
        out = []
        for i in range(self.n_draws):
            f_theta = rng.uniform(*self.theta_scale, size=3)
            f_tau_e = math.exp(rng.uniform(math.log(self.tau_e_scale[0]), math.log(self.tau_e_scale[1])))
            f_tau_m = math.exp(rng.uniform(math.log(self.tau_m_scale[0]), math.log(self.tau_m_scale[1])))
            features: dict[str, float] = {
                "theta1": base.theta1 * float(f_theta[0]),
                "theta2": base.theta2 * float(f_theta[1]),
                "theta3": base.theta3 * float(f_theta[2]),
            }
            for joint in ("r", "phi"):
                motor = getattr(base, f"motor_{joint}")
                features[f"motor_{joint}.tau_e"] = motor.tau_e * f_tau_e
                features[f"motor_{joint}.tau_m"] = motor.tau_m * f_tau_m
            try:
                ctx = base.with_features(features)
            except SosmcError as exc:
                raise SosmcError(f"draw {i} of scenario {self.name!r} is not a valid context: {exc}") from exc
            desc = (
                f"draw {i} of {self.name}: theta = [{ctx.theta1_total:.3f}, {ctx.theta2:.3f}, {ctx.theta3:.3f}], "
                f"tau_e = {ctx.motor_r.tau_e * 1e3:.3f} ms, tau_m = {ctx.motor_r.tau_m * 1e3:.3f} ms"
            )
            if (ctx.motor_phi.tau_e, ctx.motor_phi.tau_m) != (ctx.motor_r.tau_e, ctx.motor_r.tau_m):
                desc += (f" (radial motor; rotational: tau_e = {ctx.motor_phi.tau_e * 1e3:.3f} ms, "
                         f"tau_m = {ctx.motor_phi.tau_m * 1e3:.3f} ms)")  # fmt: skip
            out.append(replace(self.base, name=f"{self.name}/{i}", description=desc, context=ctx, seed=self.seed + i))
        return tuple(out)

    def to_dict(self) -> dict[str, Any]:
        """The set's definition and its resolved draws, each with its context (for result provenance)."""
        return {
            "name": self.name,
            "description": self.description,
            "n_draws": self.n_draws,
            "seed": self.seed,
            "theta_scale": list(self.theta_scale),
            "tau_e_scale": list(self.tau_e_scale),
            "tau_m_scale": list(self.tau_m_scale),
            "base": self.base.to_dict(),
            "draws": [d.to_dict() for d in self.draws()],
        }


AnyScenario = Scenario | RandomizedScenario

_P = PlantParams()
_NOMINAL = Context()


def _both_motors(**features: float) -> Context:
    """The nominal context with ``features`` (``"tau_e"``, ``"tau_m"``) set on both motors."""
    return _NOMINAL.replace(**{f"motor_{j}.{k}": v for k, v in features.items() for j in ("r", "phi")})


def _suite() -> dict[str, AnyScenario]:
    noisy = {
        j: Sensor(noise_q=SENSOR_NOISE_STD[k], noise_q_dot=SENSOR_NOISE_STD[k + 2], quantization=ENCODER_RESOLUTION[k])
        for k, j in enumerate(("r", "phi"))
    }
    items: list[AnyScenario] = [
        Scenario("nominal", "The paper's benchmark: Table 2 plant with motors, circle of 2 s, alpha = 1.", _NOMINAL),
        Scenario("alpha_0.5", "Initial estimate too small: theta_hat(0) = 0.5 * [15, 5, 25/3].",
                 Context.from_alpha(0.5)),
        Scenario("alpha_2", "Initial estimate too large: theta_hat(0) = 2 * [15, 5, 25/3].", Context.from_alpha(2.0)),
        Scenario(
            "slow_electrics",
            f"Slow motor electrics: tau_e x 4 = {4 * _P.tau_e * 1e3:.1f} ms (inductance L x 4).",
            _both_motors(tau_e=4.0 * _P.tau_e),
        ),
        Scenario(
            "strong_back_emf",
            f"Strong back-emf: tau_m x 0.5 = {0.5 * _P.tau_m * 1e3:.2f} ms (torque constant k_m x sqrt(2)).",
            _both_motors(tau_m=0.5 * _P.tau_m),
        ),
        Scenario(
            "payload",
            "A 3 kg point payload at the end effector: theta1 + 3 kg (the controllers keep the nominal model).",
            _NOMINAL.replace(payload=3.0),
        ),
        Scenario(
            "noisy_sensors",
            "Noisy sensors: noise std 1e-5 m, 1e-5 rad on q and 1e-3 m/s, 1e-3 rad/s on q_dot; "
            "positions quantized to 1e-5 m, 1e-5 rad.",
            replace(_NOMINAL, sensor_r=noisy["r"], sensor_phi=noisy["phi"]),
        ),
        Scenario(
            "fast_circle",
            "The paper's circle driven faster: one revolution per 1.5 s instead of 2 s.",
            replace(_NOMINAL, path=CirclePath(period=1.5)),
        ),
        Scenario(
            "figure_eight",
            "A figure eight around (0.5, 0) m: width 0.1 m, height 0.25 m, 2 s per figure.",
            replace(_NOMINAL, path=FigureEightPath()),
        ),
        RandomizedScenario(
            "randomized",
            "8 seeded plant draws: each theta x U(0.8, 1.25), tau_e and tau_m x log-U(0.5, 2).",
        ),
    ]
    return {s.name: s for s in items}


#: The suite: name -> scenario (or randomized set), in leaderboard order.
SCENARIOS: dict[str, AnyScenario] = _suite()


def get_scenario(name: str) -> AnyScenario:
    """The scenario (or randomized set) called ``name``.

    Raises
    ------
    ValueError
        If ``name`` is unknown; the message lists the available names.
    """
    if name not in SCENARIOS:
        raise SosmcError(f"Unknown scenario {name!r}. Available: {list(SCENARIOS)}")
    return SCENARIOS[name]


def expand(scenario: AnyScenario) -> tuple[Scenario, ...]:
    """The fixed scenarios that make up ``scenario``: itself, or the draws of a randomized set."""
    if isinstance(scenario, RandomizedScenario):
        return scenario.draws()
    if isinstance(scenario, Scenario):
        return (scenario,)
    raise SosmcError(f"expected a Scenario or RandomizedScenario, got {type(scenario).__name__}")


__all__ = [
    "DEFAULT_SEED",
    "ENCODER_RESOLUTION",
    "LEGACY_KEYWORDS",
    "MAX_CONTEXT_FILE_BYTES",
    "SCENARIOS",
    "SENSOR_NOISE_STD",
    "SUITE_VERSION",
    "AnyScenario",
    "RandomizedScenario",
    "Scenario",
    "expand",
    "get_scenario",
    "scenario_from_file",
]
