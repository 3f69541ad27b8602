"""Wrappers for RTRobot environments: residual control on top of a reference controller,
and domain randomization of the plant (and of the base controller's initial estimate).

>>> import gymnasium as gym
>>> import sosmc_gym
>>> env = gym.make("RTRobotResidual-v0")           # adaptive SOSMC, gamma = 100, in the loop
>>> env.observation_space.shape
(26,)

Neither wrapper imports torch: they are part of the core package.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from ..controllers import AdaptiveSOSMC, ComputedTorquePD, Kelly, ReferenceController, make_controller
from ..controllers.base import command_to_action
from ..errors import SosmcError, check_positive
from ..sim.kernel import N_OBS, O_Q_D, O_Q_DDOT_D, O_Q_DOT_D
from ..sim.params import THETA_HAT_NOMINAL, PlantParams

_O_PHI_DOT_D = O_Q_DOT_D + 1  # phi_dot_d in the RTRobot observation

#: Base controllers selectable by name in :class:`ResidualAction` (name -> default keyword arguments).
BASE_CONTROLLERS: dict[str, dict[str, float]] = {
    "sosmc": {"gamma": 100.0},
    "sosmc_modified": {"gamma": 100.0},
    "kelly": {"gamma": 100.0},
    "pd": {},
}

#: Default residual scale [N, N m]: ``u = u_base + scale * a`` with ``a`` in [-1, 1].
DEFAULT_RESIDUAL_SCALE = (10.0, 20.0)

# Divisors that bring each feature of the extended observation to order one on the nominal
# benchmark (measured standard deviations over an SOSMC gamma=100 episode, rounded); public for the
# batched tasks (:mod:`sosmc_gym.envs.residual_vec`) and the exported observation contract.
OBS_SCALE = np.array([
    0.5, 0.5, 0.5, 1.5,            # r, phi, r_dot, phi_dot [m, rad, m/s, rad/s]
    0.5, 0.5, 0.5, 1.5, 2.0, 6.0,  # r_d, phi_d, r_dot_d, phi_dot_d, r_ddot_d, phi_ddot_d
    1e-4, 2e-4, 1e-3, 5e-3,        # rbar, phibar, rbar_dot, phibar_dot
])  # fmt: skip
U_SCALE = np.array([50.0, 100.0])  # u_base [N, N m]
S_SCALE = np.array([3e-4, 5e-4])  # s (SOSMC) [m, rad]
S_DOT_SCALE = np.array([1.5e-3, 7e-3])  # s_dot (SOSMC) or v (Kelly) [m/s, rad/s]
THETA_SCALE = 0.2  # relative deviation of theta_hat from the nominal model [1]
#: Every feature of the extended observation is clipped to [-OBS_CLIP, OBS_CLIP].
OBS_CLIP = 10.0

#: Names of the residual observation's features, in order (26 entries).
RESIDUAL_OBS_NAMES = (
    *(f"{n}/scaled" for n in (
        "r", "phi", "r_dot", "phi_dot", "r_d", "phi_d", "r_dot_d", "phi_dot_d", "r_ddot_d", "phi_ddot_d",
        "rbar", "phibar", "rbar_dot", "phibar_dot",
    )),
    "u_base_F/50N", "u_base_T/100Nm",
    "s_r/3e-4", "s_phi/5e-4", "s_dot_r/1.5e-3", "s_dot_phi/7e-3",
    "theta_hat1_rel/0.2", "theta_hat2_rel/0.2", "theta_hat3_rel/0.2",
    "sin_phase", "cos_phase", "progress",
)  # fmt: skip
N_RESIDUAL_OBS = len(RESIDUAL_OBS_NAMES)

#: Residual observations selectable by name (``observation=``): ``"full"`` (the default: the 26 features of
#: :data:`RESIDUAL_OBS_NAMES`), ``"invariant"`` (the 21 of :data:`INVARIANT_OBS_NAMES`: no episode clock, no
#: absolute angle, the phi-channels signed by ``sigma = sign(phi_dot_d)``, :func:`path_sense`) or ``"turning"``
#: (the same 21 features signed by the reference path's turning sense instead, :func:`turning_sense`) or
#: ``"turning_wide"`` (the turning one with the sliding variables ``s`` scaled :data:`WIDE_S_FACTOR` times wider).
RESIDUAL_OBSERVATIONS = ("full", "invariant", "turning", "turning_wide")
#: The residual observations of the 21 invariant features (they differ in their ``sigma`` and ``s`` scale only).
INVARIANT_OBSERVATIONS = ("invariant", "turning", "turning_wide")
#: ``"turning_wide"`` divides ``s`` by this many times :data:`S_SCALE` (3e-3 m, 5e-3 rad): with an agent in the
#: loop ``s`` settles at offsets of several mm (it integrates the tracking error: ``s_dot = qbar_dot + K_d qbar
#: + K_p z - Lambda s`` with ``z`` the integral of ``qbar``), where the 3e-4 m scale clips it at ``OBS_CLIP``.
WIDE_S_FACTOR = 10.0
#: The divisors of ``s`` in ``"turning_wide"`` [m, rad] (``WIDE_S_FACTOR * S_SCALE``, written out as its names).
S_SCALE_WIDE = np.array([3e-3, 5e-3])

# The full observation's features the invariant one keeps (in the same order), and which of them are
# phi-channels (odd under the mirror phi -> -phi, multiplied by sigma).
_DROPPED = ("phi/scaled", "phi_d/scaled", "sin_phase", "cos_phase", "progress")
_PHI_CHANNELS = ("phi_dot/scaled", "phi_dot_d/scaled", "phi_ddot_d/scaled", "phibar/scaled", "phibar_dot/scaled",
                 "u_base_T/100Nm", "s_phi/5e-4", "s_dot_phi/7e-3")  # fmt: skip
#: Indices into the full residual observation (:data:`RESIDUAL_OBS_NAMES`) of the invariant one's features.
INVARIANT_OBS_INDEX = tuple(i for i, n in enumerate(RESIDUAL_OBS_NAMES) if n not in _DROPPED)
#: Names of the invariant residual observation's features, in order (21 entries); ``sigma_`` marks the
#: phi-channels multiplied by ``sigma`` (:func:`path_sense`).
INVARIANT_OBS_NAMES = tuple(
    ("sigma_" + RESIDUAL_OBS_NAMES[i]) if RESIDUAL_OBS_NAMES[i] in _PHI_CHANNELS else RESIDUAL_OBS_NAMES[i]
    for i in INVARIANT_OBS_INDEX
)
N_INVARIANT_OBS = len(INVARIANT_OBS_NAMES)
#: Names of the ``"turning_wide"`` observation's features: :data:`INVARIANT_OBS_NAMES` with the ``s`` scales
#: :data:`WIDE_S_FACTOR` times wider.
TURNING_WIDE_OBS_NAMES = tuple(
    n.replace("s_r/3e-4", "s_r/3e-3").replace("s_phi/5e-4", "s_phi/5e-3") for n in INVARIANT_OBS_NAMES
)
_INV_INDEX = np.array(INVARIANT_OBS_INDEX)
_INV_PHI = np.array([n.startswith("sigma_") for n in INVARIANT_OBS_NAMES])


def check_residual_observation(observation: str) -> str:
    """``observation`` if it is one of :data:`RESIDUAL_OBSERVATIONS`, else :class:`SosmcError` naming them."""
    if not isinstance(observation, str) or observation not in RESIDUAL_OBSERVATIONS:
        raise SosmcError(f"Unknown residual observation {observation!r}. Available: {list(RESIDUAL_OBSERVATIONS)}")
    return observation


def residual_obs_names(observation: str) -> tuple[str, ...]:
    """The feature names of a residual observation kind (:data:`RESIDUAL_OBSERVATIONS`), without memory."""
    check_residual_observation(observation)
    if observation == "full":
        return RESIDUAL_OBS_NAMES
    return TURNING_WIDE_OBS_NAMES if observation == "turning_wide" else INVARIANT_OBS_NAMES


def s_scale(observation: str) -> np.ndarray:
    """The divisors of ``s`` [m, rad] in a residual observation kind (a copy): :data:`S_SCALE`, or
    :data:`S_SCALE_WIDE` for ``"turning_wide"``."""
    check_residual_observation(observation)
    return (S_SCALE_WIDE if observation == "turning_wide" else S_SCALE).copy()


def path_sense(phi_dot_d: np.ndarray | float) -> np.ndarray:
    """``sigma``: the sign of the reference's angular rate, ``+1`` where ``phi_dot_d >= 0`` (0 included), else ``-1``.

    Parameters
    ----------
    phi_dot_d : float or ndarray
        ``phi_dot_d`` at the sample [rad/s] (feature 7 of the RTRobot observation); NaN counts as 0.

    Returns
    -------
    ndarray of float64, the shape of ``phi_dot_d``
        ``sigma`` [1]; under the mirror ``phi -> -phi`` it changes sign (except where ``phi_dot_d == 0``).
    """
    return np.where(np.asarray(phi_dot_d, dtype=np.float64) < 0.0, -1.0, 1.0)


def turning_sense(obs: np.ndarray) -> np.ndarray:
    r"""``sigma`` of the ``"turning"`` observation: the sign of the reference path's signed curvature, ``+1`` where
    the path turns left (counter-clockwise) or goes straight, ``-1`` where it turns right.

    In polar coordinates the planar cross product of the reference's velocity and acceleration is

    .. math:: \kappa = \dot r_d (r_d \ddot\phi_d + 2 \dot r_d \dot\phi_d)
              - r_d \dot\phi_d (\ddot r_d - r_d \dot\phi_d^2)
              = \dot x_d \ddot y_d - \dot y_d \ddot x_d,

    the numerator of the path's signed curvature. It is invariant under a rotation ``phi -> phi + c`` and
    changes sign under the mirror ``phi -> -phi``, like :func:`path_sense`; unlike that one (``sign(phi_dot_d)``,
    which flips twice per revolution on a circle that does not enclose the robot's axis, the benchmark circle
    among them) it is constant along any circle, wherever its centre: the policy never sees the phi-channels
    flip on a circle. It flips only at a path's inflection points (twice per period of a figure eight).

    Parameters
    ----------
    obs : ndarray, shape (..., 14)
        RTRobot observations (:data:`~sosmc_gym.envs.env.OBS_NAMES`, SI units); only the reference
        ``r_d``, ``r_dot_d``, ``phi_dot_d``, ``r_ddot_d``, ``phi_ddot_d`` are read. NaN counts as 0.

    Returns
    -------
    ndarray of float64, shape ``obs.shape[:-1]``
        ``sigma`` [1], ``+1`` where ``kappa >= 0`` (0 and NaN included), else ``-1``.
    """
    o = np.asarray(obs, dtype=np.float64)
    r, r_dot, phi_dot = o[..., O_Q_D], o[..., O_Q_DOT_D], o[..., O_Q_DOT_D + 1]
    r_ddot, phi_ddot = o[..., O_Q_DDOT_D], o[..., O_Q_DDOT_D + 1]
    kappa = r_dot * (r * phi_ddot + 2.0 * r_dot * phi_dot) - r * phi_dot * (r_ddot - r * phi_dot * phi_dot)
    return np.where(kappa < 0.0, -1.0, 1.0)


def observation_sense(observation: str, obs: np.ndarray) -> np.ndarray:
    """``sigma`` of an invariant residual observation kind (:data:`INVARIANT_OBSERVATIONS`) for RTRobot
    observations ``obs`` (shape ``(..., 14)``): :func:`path_sense` for ``"invariant"``, :func:`turning_sense`
    for ``"turning"`` and ``"turning_wide"``; shape ``obs.shape[:-1]``."""
    if observation == "invariant":
        return path_sense(np.asarray(obs, dtype=np.float64)[..., _O_PHI_DOT_D])
    if observation in ("turning", "turning_wide"):
        return turning_sense(obs)
    raise SosmcError(f"observation {observation!r} has no sigma. Available: {list(INVARIANT_OBSERVATIONS)}")


#: The channels of the residual observation a memory (``history=K``) keeps per past sample: the base command
#: and the sliding variables (names as in the observation), then the agent's own action (clipped to [-1, 1]).
HISTORY_CHANNELS = ("u_base_F/50N", "u_base_T/100Nm", "s_r/3e-4", "s_phi/5e-4", "s_dot_r/1.5e-3",
                    "s_dot_phi/7e-3")  # fmt: skip
#: Entries per remembered sample: the :data:`HISTORY_CHANNELS` and the 2 action components.
N_HISTORY_ENTRIES = len(HISTORY_CHANNELS) + 2
#: ``history=``: at most this many remembered samples.
MAX_HISTORY = 64


def check_history(history: Any) -> int:
    """``history`` as an int in ``[0, MAX_HISTORY]``, else :class:`SosmcError` naming it."""
    if isinstance(history, (bool, np.bool_)) or not isinstance(history, (int, np.integer)) \
            or not 0 <= int(history) <= MAX_HISTORY:
        raise SosmcError(f"history must be an int of remembered samples in [0, {MAX_HISTORY}], got {history!r}")
    return int(history)


def history_index(obs_names: Sequence[str]) -> np.ndarray:
    """Indices into a residual observation (``obs_names``: full or invariant) of :data:`HISTORY_CHANNELS`
    (in the invariant one the angular channels are the ``sigma_``-signed ones; a channel is matched by its name
    before the ``/``, so that ``"turning_wide"``'s ``s_r/3e-3`` is the channel ``s_r/3e-4``)."""
    quantity = [n.split("/")[0] for n in obs_names]
    out = []
    for n in HISTORY_CHANNELS:
        q = n.split("/")[0]
        out.append(quantity.index(q) if q in quantity else quantity.index("sigma_" + q))
    return np.array(out)


def history_names(obs_names: Sequence[str], history: int) -> tuple[str, ...]:
    """Names of the memory features appended to ``obs_names`` by ``history`` (newest sample first):
    ``"<name>@k-j"`` for ``j = 1..history``, the channels then ``"a_F"``, ``"a_T"``."""
    base = [obs_names[i] for i in history_index(obs_names)] + ["a_F", "a_T"]
    return tuple(f"{n}@k-{j}" for j in range(1, history + 1) for n in base)


def push_history(memory: np.ndarray, features: np.ndarray, action: np.ndarray, index: np.ndarray) -> None:
    """Shift ``memory`` (float32, shape (..., K * N_HISTORY_ENTRIES), newest first) by one sample in place and
    write the sample just left behind: ``features[..., index]`` (its observation's channels) and ``action``
    (the action taken there, clipped to [-1, 1])."""
    m = N_HISTORY_ENTRIES
    memory[..., m:] = memory[..., :-m].copy()
    memory[..., : m - 2] = features[..., index]
    memory[..., m - 2 : m] = np.clip(action, -1.0, 1.0)


def invariant_features(full: np.ndarray, sigma: np.ndarray | float) -> np.ndarray:
    """The invariant residual observation from the full one: its 21 features, the phi-channels times ``sigma``.

    Parameters
    ----------
    full : ndarray of float32, shape (..., 26)
        Full residual observations (:data:`RESIDUAL_OBS_NAMES`, scaled and clipped).
    sigma : float or ndarray, shape (...)
        :func:`path_sense` of each row [1] (+1 or -1).

    Returns
    -------
    ndarray of float32, shape (..., 21)
        :data:`INVARIANT_OBS_NAMES`; a sign change is exact, so each entry is a full feature or its negative.
    """
    out = np.asarray(full, dtype=np.float32)[..., _INV_INDEX]
    sg = np.asarray(sigma, dtype=np.float32)[..., None]
    out[..., _INV_PHI] = out[..., _INV_PHI] * sg
    return out


def _rtrobot(env: gym.Env) -> Any:
    from .env import RTRobotEnv

    base = env.unwrapped
    if not isinstance(base, RTRobotEnv):
        raise SosmcError(f"env must be an RTRobot environment, got {type(base).__name__}")
    return base


def make_base_controller(base: str | ReferenceController, **kwargs: Any) -> ReferenceController:
    """A base controller from a name in :data:`BASE_CONTROLLERS` (with its defaults) or an instance.

    Parameters
    ----------
    base : str or ReferenceController
        ``"sosmc"`` (adaptive SOSMC, gamma = 100 by default), ``"sosmc_modified"``, ``"kelly"``
        (gamma = 100 by default), ``"pd"``, or a controller instance (used as is; then ``kwargs``
        must be empty).
    **kwargs
        Constructor arguments overriding the defaults (``gamma``, ``alpha``, ...).
    """
    if isinstance(base, ReferenceController):
        if kwargs:
            raise TypeError(f"keyword arguments {sorted(kwargs)} given with a controller instance")
        return base
    if base not in BASE_CONTROLLERS:
        raise SosmcError(f"Unknown base controller {base!r}. Available: {sorted(BASE_CONTROLLERS)}")
    return make_controller(base, **{**BASE_CONTROLLERS[base], **kwargs})


def with_alpha(ctrl: ReferenceController, alpha: float) -> ReferenceController:
    """A fresh copy of ``ctrl`` (same law, gains, ``Ts``, ``u_max``) with initial estimate scale ``alpha``."""
    check_positive("alpha", alpha, "1")
    common = {"gains": ctrl.gains, "Ts": ctrl.Ts, "u_max": ctrl.u_max}
    if isinstance(ctrl, AdaptiveSOSMC):
        return AdaptiveSOSMC(gamma=ctrl.gamma, alpha=alpha, modified=ctrl.modified, **common)
    if isinstance(ctrl, Kelly):
        return Kelly(gamma=ctrl.gamma, alpha=alpha, **common)
    if isinstance(ctrl, ComputedTorquePD):
        return ComputedTorquePD(alpha=alpha, **common)
    raise SosmcError(f"cannot change alpha of a {type(ctrl).__name__}")


class ResidualAction(gym.Wrapper):
    r"""Residual control: a reference controller runs in the loop, the agent adds a bounded correction.

    At sample ``k`` the base controller computes ``u_base_k`` from the RTRobot observation
    (advancing its own states), and the command sent to the robot is

    .. math:: u_k = u_{base,k} + \mathrm{scale} \odot a_k, \qquad a_k \in [-1, 1]^2

    passed to the wrapped env as the action ``clip(u_k / u_max, -1, 1)`` (float32), exactly as
    the controller alone would act, so a zero action reproduces the base controller's episode
    bit for bit. The reward, termination and ``info`` are the wrapped env's; ``info`` also holds
    ``u_base`` and ``u_residual`` [N, N m]. With ``observation="invariant"`` the angular residual
    is signed by the path's turning sense: ``u_k = u_base,k + scale * [a_r, sigma_k a_phi]`` (below).

    ## Observation Space

    ``observation="full"`` (the default): ``Box(-10, 10, (26,), float32)``, names in
    :data:`RESIDUAL_OBS_NAMES`; each feature is divided by a fixed scale that makes it of order
    one on the nominal benchmark, then clipped to ``[-OBS_CLIP, OBS_CLIP]``:

    | Num   | Feature | Scale | Unit |
    |-------|---------|-------|------|
    | 0-13  | the RTRobot observation (``OBS_NAMES``) | 0.5 to 6; errors 1e-4 m, 2e-4 rad, 1e-3 m/s, 5e-3 rad/s | SI |
    | 14-15 | ``u_base_k`` | 50 N, 100 N m | N, N m |
    | 16-17 | ``s`` after the sample's update (SOSMC; 0 for Kelly and PD) | 3e-4 m, 5e-4 rad | m, rad |
    | 18-19 | ``s_dot_k`` (SOSMC), ``v_k`` (Kelly), 0 (PD) | 1.5e-3 m/s, 7e-3 rad/s | m/s, rad/s |
    | 20-22 | ``theta_hat / theta_nominal - 1`` (after the update) | 0.2 | 1 |
    | 23-24 | ``sin``, ``cos`` of the path phase ``2 pi t / period`` | 1 | 1 |
    | 25    | episode progress ``k / n_steps`` | 1 | 1 |

    ``observation="invariant"``: ``Box(-10, 10, (21,), float32)``, names in :data:`INVARIANT_OBS_NAMES`:
    the full features without the absolute angles ``phi``, ``phi_d`` and the episode clock (23-25),
    every phi-channel multiplied by ``sigma_k = sign(phi_dot_d,k)`` (+1 where ``phi_dot_d,k = 0``;
    :func:`path_sense`), each entry exactly a full feature or its negative:

    | Num   | Feature | Full Num | Unit |
    |-------|---------|----------|------|
    | 0-1   | ``r``, ``r_dot`` | 0, 2 | m, m/s |
    | 2     | ``sigma phi_dot`` | 3 | rad/s |
    | 3-4   | ``r_d``, ``r_dot_d`` | 4, 6 | m, m/s |
    | 5     | ``sigma phi_dot_d`` (= ``abs(phi_dot_d)``) | 7 | rad/s |
    | 6     | ``r_ddot_d`` | 8 | m/s^2 |
    | 7     | ``sigma phi_ddot_d`` | 9 | rad/s^2 |
    | 8-11  | ``rbar``, ``sigma phibar``, ``rbar_dot``, ``sigma phibar_dot`` | 10-13 | m, rad, m/s, rad/s |
    | 12-13 | ``u_base``: ``F``, ``sigma T`` | 14-15 | N, N m |
    | 14-15 | ``s``: ``s_r``, ``sigma s_phi`` | 16-17 | m, rad |
    | 16-17 | ``s_dot`` (or ``v``): radial, ``sigma`` angular | 18-19 | m/s, rad/s |
    | 18-20 | ``theta_hat / theta_nominal - 1`` | 20-22 | 1 |

    Why: the robot (``H(r)``, ``C(r, r_dot, phi_dot)``, odd friction), the reference laws and their
    adaptation are invariant to a rotation ``phi -> phi + c`` and equivariant under the mirror
    ``phi -> -phi`` (``T``, ``s_phi``, ``s_dot_phi``, every phi-channel change sign, ``theta_hat`` does
    not). These features are invariant under both (``sigma`` flips with the mirror), and so is the
    agent's action once ``a_phi`` is signed by ``sigma``: a path rotated about the robot's axis is the
    same episode for the policy (up to rounding), its mirror image (the clockwise circle of the
    counter-clockwise one) the mirrored episode. The circle's start ``phase`` alone is such a rotation
    only for a circle centred on the axis; the benchmark circle (centre (0.5, 0) m) started later is a
    time shift, whose episode differs by its start (rotate the centre with the phase for the rotation).
    On a path around which ``phi_dot_d`` changes sign (the benchmark circle: twice per revolution, where
    the path is tangent to a ray), ``sigma`` and the phi-channels flip there.

    ``observation="turning"``: the same 21 features and signed action with ``sigma_k`` the sign of the reference
    path's curvature (:func:`turning_sense`), which has the same two symmetries and is constant along any circle.

    ``observation="turning_wide"``: the turning observation with ``s`` divided by 3e-3 m and 5e-3 rad
    (:data:`WIDE_S_FACTOR` times :data:`S_SCALE`; names in :data:`TURNING_WIDE_OBS_NAMES`), so that the offsets
    ``s`` settles at with an agent in the loop (several mm) are not clipped.

    ## Arguments

    | Parameter | Type | Default | Unit | Description |
    |-----------|------|---------|------|-------------|
    | env | gym.Env | - | - | an RTRobot env (possibly wrapped) |
    | base | str or ReferenceController | "sosmc" | - | base controller: a name in ``BASE_CONTROLLERS`` or an instance |
    | scale | tuple of float | (10.0, 20.0) | N, N m | residual bound per joint |
    | observation | str | "full" | - | ``"full"`` (26) or ``INVARIANT_OBSERVATIONS`` (21, sigma-signed action) |
    | history | int | 0 | samples | memory: the last ``history`` samples' channels appended (below) |
    | **base_kwargs | | | | constructor overrides of a named base (``gamma``, ``alpha``) |

    ## Memory (``history=K``)

    With ``K > 0`` the observation is followed by ``K * 8`` features (:func:`history_names`): for each of the
    last ``K`` samples ``k-1, ..., k-K`` (newest first) that sample's :data:`HISTORY_CHANNELS` (``u_base``, ``s``,
    ``s_dot`` as they were observed, sigma-signed in the invariant observation) and the action the agent took
    there, clipped to ``[-1, 1]``; zeros before the episode's first sample. A memoryless policy sees, per sample,
    only where the base controller stands; with the history it can see how the plant answered the last commands
    (the actuator lag ``tau_e``, the mass and inertia errors the adaptation has not absorbed yet), an adaptation
    signal in the sense of RMA's state-action history (Kumar et al., 2021).

    The base controller's initial estimate scale ``alpha`` can be changed between episodes with
    :meth:`set_base_alpha` (domain randomization, off-nominal scenarios).
    """

    def __init__(
        self,
        env: gym.Env,
        base: str | ReferenceController = "sosmc",
        scale: Sequence[float] = DEFAULT_RESIDUAL_SCALE,
        observation: str = "full",
        history: int = 0,
        **base_kwargs: Any,
    ) -> None:
        super().__init__(env)
        self._rt = _rtrobot(env)
        self.observation_kind = check_residual_observation(observation)
        self.history = check_history(history)
        self._invariant = observation in INVARIANT_OBSERVATIONS
        sc = np.broadcast_to(np.asarray(scale, dtype=np.float64), (2,))
        for j, v in enumerate(sc):
            check_positive(f"scale[{j}]", float(v), "N" if j == 0 else "N m")
        self.scale = (float(sc[0]), float(sc[1]))
        self._scale = np.asarray(self.scale)
        self.base_controller = make_base_controller(base, **base_kwargs)
        self.base_controller.bind_env(self._rt)
        self._u_max = np.asarray(self._rt.u_max)
        self.action_space = spaces.Box(-1.0, 1.0, shape=(2,), dtype=np.float32)
        names = residual_obs_names(observation)
        self._s_scale = s_scale(observation)
        self._n_base = len(names)
        self._hist_index = history_index(names)
        self.obs_names = names + history_names(names, self.history)
        self.observation_space = spaces.Box(-OBS_CLIP, OBS_CLIP, shape=(len(self.obs_names),), dtype=np.float32)
        self._memory = np.zeros(self.history * N_HISTORY_ENTRIES, dtype=np.float32)
        self._last = np.zeros(self._n_base, dtype=np.float32)  # the last observation's own features
        self._theta_nom = np.asarray(THETA_HAT_NOMINAL)
        self._u_base = np.zeros(2)
        self._sigma = 1.0  # path_sense of the last observation (the invariant observation's action sign)
        self._omega = 2.0 * np.pi / self._rt.trajectory.period

    @property
    def base_alpha(self) -> float:
        """Initial-estimate scale of the base controller [1]."""
        return self.base_controller.alpha

    def set_base_alpha(self, alpha: float) -> None:
        """Replace the base controller by a copy with ``theta_hat(0) = alpha * nominal``; takes effect at reset."""
        self.base_controller = with_alpha(self.base_controller, alpha)
        self.base_controller.bind_env(self._rt)

    def _features(self, obs: np.ndarray) -> np.ndarray:
        """Compute ``u_base`` for ``obs`` (advancing the controller) and build the extended observation
        without the memory."""
        ctrl = self.base_controller
        self._u_base = ctrl.compute(obs)
        if isinstance(ctrl, AdaptiveSOSMC):
            s, s_dot = ctrl.s, ctrl.s_dot
        elif isinstance(ctrl, Kelly):
            s, s_dot = np.zeros(2), ctrl.v
        else:
            s, s_dot = np.zeros(2), np.zeros(2)
        rt = self._rt
        t = rt.t
        feat = np.concatenate([
            np.asarray(obs, dtype=np.float64)[:N_OBS] / OBS_SCALE,
            self._u_base / U_SCALE,
            s / self._s_scale,
            s_dot / S_DOT_SCALE,
            (ctrl.theta_hat / self._theta_nom - 1.0) / THETA_SCALE,
            [np.sin(self._omega * t), np.cos(self._omega * t), t / (rt.n_steps * rt.Ts)],
        ])  # fmt: skip
        full = np.clip(feat, -OBS_CLIP, OBS_CLIP).astype(np.float32)
        if not self._invariant:
            return full
        self._sigma = float(observation_sense(self.observation_kind, obs))
        return invariant_features(full, self._sigma)

    @property
    def sigma(self) -> float:
        """``sigma`` of the current observation (:func:`path_sense` of its ``phi_dot_d``; 1 for ``"full"``) [1]."""
        return self._sigma

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None) -> tuple[np.ndarray, dict]:
        obs, info = self.env.reset(seed=seed, options=options)
        # the episode's context (options["context"] may have changed it): its Ts, u_max and path period
        self.base_controller.bind_env(self._rt)
        self._u_max = np.asarray(self._rt.u_max)
        self._omega = 2.0 * np.pi / self._rt.trajectory.period
        self.base_controller.reset()
        self._memory[:] = 0.0
        return self._remember(self._features(obs), None), {**info, "u_base": self._u_base.copy()}

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict]:
        a = np.asarray(action, dtype=np.float64).reshape(-1)
        if a.shape != (2,) or not np.all(np.isfinite(a)):
            raise SosmcError(f"action must be 2 finite numbers, got {np.asarray(action).tolist()}")
        u_res = self._scale * np.clip(a, -1.0, 1.0)
        if self._invariant:
            u_res[1] *= self._sigma  # exact: the policy acts in the path's turning sense
        u = self._u_base + u_res
        inner = command_to_action(u, self._u_max)
        obs, reward, terminated, truncated, info = self.env.step(inner)
        info = {**info, "u_base": self._u_base.copy(), "u_residual": u_res}
        if terminated or truncated:
            # no further command is needed; keep the features finite without advancing the controller twice
            return self._remember(self._features_frozen(obs), a), reward, terminated, truncated, info
        return self._remember(self._features(obs), a), reward, terminated, truncated, info

    def _remember(self, features: np.ndarray, action: np.ndarray | None) -> np.ndarray:
        """The observation: ``features`` followed by the memory, which first takes in the last sample (its
        features and ``action``, the action taken there; None at a reset: the memory stays empty)."""
        if not self.history:
            return features
        if action is not None:
            push_history(self._memory, self._last, action, self._hist_index)
        self._last = features
        return np.concatenate([features, self._memory])

    def _features_frozen(self, obs: np.ndarray) -> np.ndarray:
        # At the episode's end the controller's command for the last sample is never used;
        # computing it is harmless, but the measurement may be huge after a divergence.
        o = np.nan_to_num(np.asarray(obs, dtype=np.float64), nan=0.0, posinf=0.0, neginf=0.0)
        try:
            return self._features(o)
        except SosmcError:
            self._sigma = 1.0
            return np.zeros(self._n_base, dtype=np.float32)


class DomainRandomization(gym.Wrapper):
    """Resample the plant (and the residual base controller's ``alpha``) at every reset.

    Draws use the wrapper's own generator (reseeded by ``reset(seed=...)``); a None range keeps the
    value of ``plant``. Each of ``theta1, theta2, theta3`` is multiplied by its own factor drawn
    uniformly from ``theta_scale``; ``tau_e`` and ``tau_m`` are multiplied by factors drawn
    log-uniformly from ``tau_e_scale`` and ``tau_m_scale`` (``L`` and ``k_m`` varied, SPEC section 1);
    ``alpha`` is drawn uniformly. ``info["randomization"]`` holds the draw.

    Parameters
    ----------
    env : gym.Env
        An RTRobot env, possibly wrapped (a :class:`ResidualAction` inside receives ``alpha``).
    theta_scale : tuple of float, optional
        Range of the factor on each of ``theta1..3`` [1].
    tau_e_scale : tuple of float, optional
        Range of the factor on the motor electrical time constant [1] (log-uniform).
    tau_m_scale : tuple of float, optional
        Range of the factor on the motor mechanical time constant [1] (log-uniform).
    alpha : tuple of float, optional
        Range of the base controller's initial-estimate scale [1]; needs a ResidualAction inside.
    plant : PlantParams, optional
        The plant the factors apply to (default: the nominal plant).
    """

    def __init__(
        self,
        env: gym.Env,
        theta_scale: tuple[float, float] | None = (0.8, 1.25),
        tau_e_scale: tuple[float, float] | None = (0.5, 4.5),
        tau_m_scale: tuple[float, float] | None = (0.45, 2.0),
        alpha: tuple[float, float] | None = (0.4, 2.2),
        plant: PlantParams | None = None,
    ) -> None:
        super().__init__(env)
        _rtrobot(env)
        self.plant = PlantParams() if plant is None else plant
        self.ranges: dict[str, tuple[float, float]] = {}
        for name, rng in (("theta_scale", theta_scale), ("tau_e_scale", tau_e_scale),
                          ("tau_m_scale", tau_m_scale), ("alpha", alpha)):
            if rng is None:
                continue
            lo, hi = (float(v) for v in rng)
            check_positive(f"{name}[0]", lo, "1")
            if hi < lo:
                raise SosmcError(f"{name} range must have low <= high, got {rng!r}")
            self.ranges[name] = (lo, hi)
        self._residual = _find_residual(env)
        if "alpha" in self.ranges and self._residual is None:
            raise SosmcError("an alpha range needs a ResidualAction wrapper inside DomainRandomization")
        self.last_sample: dict[str, Any] = {}
        self._rng = gym.utils.seeding.np_random(None)[0]  # reseeded by reset(seed=...)

    def sample(self) -> tuple[PlantParams, float | None]:
        """Draw one plant (and alpha) from the ranges."""
        p, alpha, self.last_sample = sample_randomization(self._rng, self.ranges, self.plant)
        return p, alpha

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None) -> tuple[np.ndarray, dict]:
        if seed is not None:
            self._rng = gym.utils.seeding.np_random(seed)[0]
        plant, alpha = self.sample()
        if alpha is not None:
            self._residual.set_base_alpha(alpha)
        options = {"plant": plant, **(options or {})}
        obs, info = self.env.reset(seed=seed, options=options)
        return obs, {**info, "randomization": dict(self.last_sample)}


def sample_randomization(
    rng: np.random.Generator, ranges: dict[str, tuple[float, float]], plant: PlantParams
) -> tuple[PlantParams, float | None, dict[str, Any]]:
    """One draw of :class:`DomainRandomization`: the plant, ``alpha`` (None without its range) and the draw.

    Parameters
    ----------
    rng : numpy.random.Generator
        The generator; the draws are, in order, 3 theta factors, the tau_e factor, the tau_m factor, alpha
        (each only if its range is in ``ranges``).
    ranges : dict
        ``theta_scale``, ``tau_e_scale``, ``tau_m_scale``, ``alpha`` -> ``(low, high)`` (checked by the wrapper).
    plant : PlantParams
        The plant the factors apply to.
    """
    p = plant
    draw: dict[str, Any] = {}
    if "theta_scale" in ranges:
        f = rng.uniform(*ranges["theta_scale"], size=3)
        p = dataclasses.replace(p, theta1=p.theta1 * f[0], theta2=p.theta2 * f[1], theta3=p.theta3 * f[2])
        draw["theta_scale"] = [float(v) for v in f]
    for key, method in (("tau_e_scale", "with_tau_e"), ("tau_m_scale", "with_tau_m")):
        if key in ranges:
            lo, hi = ranges[key]
            f = float(np.exp(rng.uniform(np.log(lo), np.log(hi))))
            tau = (p.tau_e if key == "tau_e_scale" else p.tau_m) * f
            p = getattr(p, method)(tau)
            draw[key] = f
    alpha = None
    if "alpha" in ranges:
        alpha = float(rng.uniform(*ranges["alpha"]))
        draw["alpha"] = alpha
    return p, alpha, draw


def _find_residual(env: gym.Env) -> ResidualAction | None:
    e: Any = env
    while isinstance(e, gym.Wrapper):
        if isinstance(e, ResidualAction):
            return e
        e = e.env
    return None


def make_residual_env(
    base: str | ReferenceController = "sosmc",
    scale: Sequence[float] = DEFAULT_RESIDUAL_SCALE,
    gamma: float | None = None,
    alpha: float | None = None,
    observation: str = "full",
    history: int = 0,
    **env_kwargs: Any,
) -> ResidualAction:
    """The entry point of ``"RTRobotResidual-v0"``: an :class:`~sosmc_gym.RTRobotEnv` in a :class:`ResidualAction`.

    Parameters
    ----------
    base : str or ReferenceController
        Base controller name (``"sosmc"``, ``"sosmc_modified"``, ``"kelly"``, ``"pd"``) or instance.
    scale : tuple of float
        Residual bound [N, N m].
    gamma : float, optional
        Adaptation gain of a named adaptive base (default 100).
    alpha : float, optional
        Initial-estimate scale of a named base (default 1).
    observation : str
        ``"full"`` (26 features) or ``"invariant"`` (21, no clock, sigma-signed; :class:`ResidualAction`).
    history : int
        Samples of memory appended to the observation (:class:`ResidualAction`'s "Memory"; 0: none).
    **env_kwargs
        Arguments of :class:`~sosmc_gym.RTRobotEnv`.
    """
    from .env import RTRobotEnv

    kw: dict[str, Any] = {}
    if gamma is not None:
        kw["gamma"] = gamma
    if alpha is not None:
        kw["alpha"] = alpha
    return ResidualAction(RTRobotEnv(**env_kwargs), base=base, scale=scale, observation=observation, history=history,
                          **kw)  # fmt: skip


def make_registered_residual_env(**kwargs: Any) -> gym.Wrapper:
    """The entry point of ``"RTRobotResidual-v0"``: :func:`make_residual_env` in a
    :class:`~sosmc_gym.envs.env.ContextTimeLimit` (the limit follows the context's horizon)."""
    from .env import ContextTimeLimit

    return ContextTimeLimit(make_residual_env(**kwargs))


#: Names of the direct agent's observation (:class:`ScaledObservation`), in order (17 entries).
SCALED_OBS_NAMES = (*RESIDUAL_OBS_NAMES[:N_OBS], "sin_phase", "cos_phase", "progress")


class ScaledObservation(gym.ObservationWrapper):
    """The RTRobot observation scaled to order one, plus the path phase: the direct agent's input.

    Features 0-13 are the RTRobot observation divided by the scales of :class:`ResidualAction`
    (errors by 1e-4 m, 2e-4 rad, 1e-3 m/s, 5e-3 rad/s), then ``sin``/``cos`` of the path phase
    and the episode progress ``k / n_steps``; all clipped to ``[-OBS_CLIP, OBS_CLIP]``.
    The action is the env's own (``u = a * u_max``).
    """

    def __init__(self, env: gym.Env) -> None:
        super().__init__(env)
        self._rt = _rtrobot(env)
        self.observation_space = spaces.Box(-OBS_CLIP, OBS_CLIP, shape=(len(SCALED_OBS_NAMES),), dtype=np.float32)
        self.obs_names = SCALED_OBS_NAMES

    def observation(self, observation: np.ndarray) -> np.ndarray:
        rt = self._rt
        t = rt.t
        omega = 2.0 * np.pi / rt.trajectory.period  # of the current episode's path (a context may switch at reset)
        o = np.nan_to_num(np.asarray(observation, dtype=np.float64)[:N_OBS], nan=0.0)
        feat = np.concatenate([
            o / OBS_SCALE,
            [np.sin(omega * t), np.cos(omega * t), t / (rt.n_steps * rt.Ts)],
        ])  # fmt: skip
        return np.clip(feat, -OBS_CLIP, OBS_CLIP).astype(np.float32)
