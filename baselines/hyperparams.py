"""Hyperparameters as data: one entry per (algorithm, task).

``task`` is ``"residual"`` (a base controller in the loop, :class:`sosmc_gym.envs.wrappers.ResidualAction`)
or ``"direct"`` (the agent commands ``u`` itself, observation scaled by
:class:`sosmc_gym.envs.wrappers.ScaledObservation`). Each entry has

- ``n_envs``: parallel environments (on-policy algorithms use several);
- ``env``: RTRobotEnv keyword arguments used *for training only*: the reward options of the package
  (``reward``, ``reward_length_scale``, ``reward_clip``, ``divergence_penalty``; :class:`sosmc_gym.RTRobotEnv`,
  Rewards), given explicitly so that the shipped agents' training task stays the one they were trained on
  whatever the env's defaults;
- ``model``: keyword arguments of the SB3 algorithm's constructor; ``policy_kwargs`` holds
  ``net_arch`` (an MLP) and, where relevant, ``log_std_init`` (and for ``recurrent_ppo``, sb3-contrib's
  RecurrentPPO, its LSTM: :data:`LSTM_POLICY_KWARGS`); activation names are strings
  resolved to ``torch.nn`` classes at build time (no torch import here).

The residual agents train on the quadratic reward ``-(e_r^2 + e_phi^2) / l^2`` with ``l = 1e-4 m`` (SOSMC
gamma=100 scores about -0.5 per step) and the start-up transient clipped at ``reward_clip`` per step; the
direct agents on the log reward with the divergence penalty (:data:`TRAIN_ENV_DIRECT`).
"""

from __future__ import annotations

import json
from collections.abc import Iterable
from typing import Any

from sosmc_gym.argtypes import float_range, int_range
from sosmc_gym.errors import SosmcError
from sosmc_gym.policies.agents import ALGOS  # ``--algo``: the algorithms an agent's metadata may name

#: RTRobotEnv settings for training the residual agents (the evaluation always uses the plain benchmark env):
#: the quadratic reward clipped at 20 per step, no divergence penalty.
TRAIN_ENV: dict[str, Any] = {"reward": "quadratic", "reward_length_scale": 1e-4, "reward_clip": 20.0,
                             "divergence_penalty": False}  # fmt: skip
#: A direct agent starts far from the path (errors of cm within a few samples before it learns
#: anything), where a clipped quadratic reward is flat; it trains on the log reward
#: ``-log(1 + (e_r^2 + e_phi^2) / l^2)`` (l = 0.1 mm): about -0.7 at 0.1 mm, -9 at 1 cm, -16 at the
#: divergence threshold, informative on every scale, and on divergence pays 16 for every remaining step.
#: These are the settings the shipped direct agents trained with (then a wrapper of the training script):
#: the log cost uncapped -- ``reward_clip = 20`` never binds, since each error enters capped at 1 m and
#: ``log(1 + 2 / l^2) = 19.1`` -- and a charge of 16 per remaining step (the env's default would be the cap,
#: ``log(1 + (0.25 m / l)^2) = 15.65``).
TRAIN_ENV_DIRECT: dict[str, Any] = {"reward": "log", "reward_length_scale": 1e-4, "reward_clip": 20.0,
                                    "divergence_penalty": 16.0}  # fmt: skip

#: The recurrent part of RecurrentPPO's ``MlpLstmPolicy`` (sb3_contrib.common.recurrent.policies): one LSTM layer of
#: 64 units for the actor and a separate one for the critic (``shared_lstm`` False, ``enable_critic_lstm`` True).
#: Its state is reset at each episode start and carried over the samples of an episode.
LSTM_POLICY_KWARGS: dict[str, Any] = {"lstm_hidden_size": 64, "n_lstm_layers": 1, "shared_lstm": False,
                                      "enable_critic_lstm": True}  # fmt: skip

HYPERPARAMS: dict[tuple[str, str], dict[str, Any]] = {
    ("ppo", "residual"): {
        "n_envs": 8,
        "env": TRAIN_ENV,
        "model": {
            "n_steps": 400,  # one episode per env per rollout: 3200 samples
            "batch_size": 400,
            "n_epochs": 10,
            "learning_rate": 3e-4,
            "gamma": 0.98,
            "gae_lambda": 0.95,
            "clip_range": 0.2,
            "ent_coef": 0.0,
            "max_grad_norm": 0.5,
            "policy_kwargs": {"net_arch": [64, 64], "log_std_init": -1.5, "activation_fn": "tanh"},
        },
    },
    ("ppo", "direct"): {
        "n_envs": 8,
        "env": TRAIN_ENV_DIRECT,
        "model": {
            "n_steps": 400,
            "batch_size": 400,
            "n_epochs": 10,
            "learning_rate": 3e-4,
            "gamma": 0.98,
            "gae_lambda": 0.95,
            "clip_range": 0.2,
            "ent_coef": 0.0,
            "max_grad_norm": 0.5,
            # actions are u / u_max with u_max = (250 N, 1000 N m); the start needs hundreds of N m, so
            # exploration must be wide: exp(-1) = 0.37 (with exp(-4) the agent never left the start)
            "policy_kwargs": {"net_arch": [128, 128], "log_std_init": -1.0, "activation_fn": "tanh"},
        },
    },
    ("sac", "residual"): {
        "n_envs": 1,
        "env": TRAIN_ENV,
        "model": {
            "learning_rate": 3e-4,
            "buffer_size": 200_000,
            "learning_starts": 2_000,
            "batch_size": 256,
            "tau": 0.005,
            "gamma": 0.98,
            "train_freq": 1,
            "gradient_steps": 1,
            "ent_coef": "auto",
            "policy_kwargs": {"net_arch": [64, 64], "log_std_init": -2.0},
        },
    },
    ("sac", "direct"): {
        "n_envs": 1,
        "env": TRAIN_ENV_DIRECT,
        "model": {
            "learning_rate": 3e-4,
            "buffer_size": 200_000,
            "learning_starts": 2_000,
            "batch_size": 256,
            "tau": 0.005,
            "gamma": 0.98,
            "train_freq": 1,
            "gradient_steps": 1,
            "ent_coef": "auto",
            "policy_kwargs": {"net_arch": [128, 128], "log_std_init": -4.0},
        },
    },
    ("td3", "residual"): {
        "n_envs": 1,
        "env": TRAIN_ENV,
        "model": {
            "learning_rate": 1e-3,
            "buffer_size": 200_000,
            "learning_starts": 2_000,
            "batch_size": 256,
            "tau": 0.005,
            "gamma": 0.98,
            "train_freq": 1,
            "gradient_steps": 1,
            "action_noise_std": 0.1,  # Gaussian exploration noise, in action units
            "policy_kwargs": {"net_arch": [64, 64]},
        },
    },
    ("td3", "direct"): {
        "n_envs": 1,
        "env": TRAIN_ENV_DIRECT,
        "model": {
            "learning_rate": 1e-3,
            "buffer_size": 200_000,
            "learning_starts": 2_000,
            "batch_size": 256,
            "tau": 0.005,
            "gamma": 0.98,
            "train_freq": 1,
            "gradient_steps": 1,
            "action_noise_std": 0.05,
            "policy_kwargs": {"net_arch": [128, 128]},
        },
    },
}


def _with_lstm(entry: dict[str, Any]) -> dict[str, Any]:
    """A PPO entry for sb3-contrib's RecurrentPPO: the same settings and an LSTM (:data:`LSTM_POLICY_KWARGS`)."""
    import copy

    out = copy.deepcopy(entry)
    out["model"]["policy_kwargs"] = {**out["model"]["policy_kwargs"], **LSTM_POLICY_KWARGS}
    return out


# sb3-contrib's RecurrentPPO (MlpLstmPolicy): PPO's entries and an LSTM of 64 units before the actor's MLP and
# another before the critic's (issue 16: an agent with memory against the memoryless PPO, at the same budget)
for _task in ("residual", "direct"):
    HYPERPARAMS[("recurrent_ppo", _task)] = _with_lstm(HYPERPARAMS[("ppo", _task)])
del _task


#: The native batched path of ``sosmc-gym train`` (``--vec native``, the default): per (algorithm, task) the
#: ``n_envs`` and model overrides that replace the table's there. PPO runs 64 rows (the batched env's step costs
#: about as much for 64 rows as the scalar path's for 8, benchmarks/train_speed.py) with ``n_steps`` 50, so a
#: rollout holds the same 3200 samples and the update schedule per sample is the table's (RecurrentPPO as PPO:
#: its rollouts are then 50-sample pieces of the rows' episodes, the LSTM state carried from one rollout to the
#: next); SAC and TD3 keep one env (one gradient step per env step: more rows would change the algorithm, not only
#: its speed).
NATIVE: dict[tuple[str, str], dict[str, Any]] = {
    ("ppo", "residual"): {"n_envs": 64, "model": {"n_steps": 50}},
    ("ppo", "direct"): {"n_envs": 64, "model": {"n_steps": 50}},
    ("recurrent_ppo", "residual"): {"n_envs": 64, "model": {"n_steps": 50}},
    ("recurrent_ppo", "direct"): {"n_envs": 64, "model": {"n_steps": 50}},
    ("sac", "residual"): {"n_envs": 1, "model": {}},
    ("sac", "direct"): {"n_envs": 1, "model": {}},
    ("td3", "residual"): {"n_envs": 1, "model": {}},
    ("td3", "direct"): {"n_envs": 1, "model": {}},
}

#: ``--vec``: how the training envs are stepped (``native``: one batched env; ``dummy``/``subproc``: SB3's).
VEC_MODES = ("native", "dummy", "subproc")

#: Domain-randomization ranges of ``--randomize`` (sosmc_gym.envs.wrappers.DomainRandomization arguments):
#: each theta x U(0.8, 1.25), tau_e x log-U(0.5, 4.5), tau_m x log-U(0.45, 2), alpha ~ U(0.4, 2.2).
#: They cover the leaderboard's off-nominal plants (sosmc_gym.bench.scenarios) with some margin.
RANDOMIZATION: dict[str, tuple[float, float]] = {
    "theta_scale": (0.8, 1.25),
    "tau_e_scale": (0.5, 4.5),
    "tau_m_scale": (0.45, 2.0),
    "alpha": (0.4, 2.2),
}

#: With ``--randomize``, env ``i`` of the vector env also gets ``DR_ENV_VARIANTS[i % len]``
#: (RTRobotEnv keyword arguments): other paths and sensor noise, as in the leaderboard suite.
DR_ENV_VARIANTS: tuple[dict[str, Any], ...] = (
    {},
    {"trajectory": "figure_eight"},
    {"noise_std": [1e-5, 1e-5, 1e-3, 1e-3], "quantization": [1e-5, 1e-5]},
    {"trajectory": "circle_1.5s"},
    {},
    {"trajectory": "figure_eight"},
    {"noise_std": [1e-5, 1e-5, 1e-3, 1e-3], "quantization": [1e-5, 1e-5]},
    {},
)

#: ``learning_rate="lin_<initial>"`` (the RL Zoo's spelling): the rate falls linearly from ``initial`` to 0.
LINEAR_PREFIX = "lin_"


def learning_rate_value(value: float | str) -> Any:
    """The SB3 ``learning_rate`` for a checked value: a constant, or for ``"lin_<initial>"`` SB3's own
    ``LinearSchedule(initial, 0, 1)``, which SB3 calls with the remaining progress (1 at the start, 0 at the
    end of ``learn``), so the rate is ``initial * progress_remaining`` as in the RL Zoo's ``linear_schedule``.
    """
    if isinstance(value, str) and value.startswith(LINEAR_PREFIX):
        from stable_baselines3.common.utils import LinearSchedule

        return LinearSchedule(float(value[len(LINEAR_PREFIX):]), 0.0, 1.0)
    return value


#: The algorithms that collect whole rollouts of ``n_envs * n_steps`` samples (on-policy).
ON_POLICY = ("ppo", "recurrent_ppo")
TASKS = ("residual", "direct")


def get_hyperparams(algo: str, task: str, vec: str = "dummy") -> dict[str, Any]:
    """A deep copy of the table entry for ``(algo, task)``; unknown names raise ValueError.

    With ``vec="native"`` the :data:`NATIVE` overrides (``n_envs``, model keys) are applied.
    """
    import copy

    if algo not in ALGOS:
        raise ValueError(f"Unknown algorithm {algo!r}. Available: {list(ALGOS)}")
    if task not in TASKS:
        raise ValueError(f"Unknown task {task!r}. Available: {list(TASKS)}")
    if vec not in VEC_MODES:
        raise ValueError(f"Unknown vec {vec!r}. Available: {list(VEC_MODES)}")
    hp = copy.deepcopy(HYPERPARAMS[(algo, task)])
    if vec == "native":
        over = NATIVE[(algo, task)]
        hp["n_envs"] = over["n_envs"]
        hp["model"].update(copy.deepcopy(over["model"]))
    return hp


# ---------------------------------------------------------------------------
# what ``--set KEY=VALUE`` (train, sweep) and ``--grid KEY=V1,V2`` (sweep) may set

#: ``--timesteps``: training environment steps [1].
TIMESTEPS = int_range(1, 10**10)
#: ``--n-envs``: parallel training envs.
N_ENVS = int_range(1, 1024)


class _Bool:
    """A JSON ``true``/``false``."""

    def __contains__(self, value: object) -> bool:
        return isinstance(value, bool)

    def describe(self) -> str:
        return "true or false"


class _Either:
    """One of several specifications (a :class:`Range`, :class:`_Bool`, ...) or one of some literal values."""

    def __init__(self, *specs: Any, literals: Iterable[Any] = (), prefixes: Iterable[str] = (),
                 prefixed: Any = None) -> None:
        self.specs, self.literals, self.prefixes = specs, tuple(literals), tuple(prefixes)
        #: the range of the number after a prefix (SAC's "auto_0.1", a schedule's "lin_3e-4"); None: any number > 0
        self.prefixed = prefixed

    def __contains__(self, value: object) -> bool:
        if any(value is lit or (value == lit and type(value) is type(lit)) for lit in self.literals):
            return True
        if isinstance(value, str) and any(value.startswith(p) for p in self.prefixes):
            try:
                number = float(value.split("_", 1)[1])
            except (IndexError, ValueError):
                return False
            return number > 0 if self.prefixed is None else number in self.prefixed
        return any(value in s for s in self.specs)

    def describe(self) -> str:
        number = "number > 0" if self.prefixed is None else self.prefixed.describe()
        parts = [json.dumps(lit) for lit in self.literals] + [f'"{p}<{number}>"' for p in self.prefixes]
        return " or ".join([*parts, *(s.describe() for s in self.specs)])


class _PolicyKwargs:
    """``policy_kwargs``: the MLP of the table (``net_arch``, ``activation_fn``, ...), as a JSON object."""

    LAYER = int_range(1, 4096)

    def __init__(self, algo: str) -> None:
        self.keys: dict[str, Any] = {"net_arch": None, "activation_fn": _Either(literals=("tanh", "relu"))}
        if algo in ("ppo", "sac", "recurrent_ppo"):
            self.keys["log_std_init"] = float_range(-20.0, 2.0)
        if algo in ON_POLICY:
            self.keys["ortho_init"] = _Bool()
        if algo == "recurrent_ppo":  # MlpLstmPolicy's recurrent part (LSTM_POLICY_KWARGS)
            self.keys["lstm_hidden_size"] = int_range(1, 4096)
            self.keys["n_lstm_layers"] = int_range(1, 16)
            self.keys["shared_lstm"] = _Bool()
            self.keys["enable_critic_lstm"] = _Bool()
        if algo in ("sac", "td3"):
            self.keys["n_critics"] = int_range(1, 10)
            self.keys["share_features_extractor"] = _Bool()

    def _net_arch_ok(self, v: object) -> bool:
        def layers(x: object) -> bool:
            return isinstance(x, list) and 0 < len(x) <= 16 and all(n in self.LAYER for n in x)

        if isinstance(v, dict):
            return bool(v) and set(v) <= {"pi", "vf", "qf"} and all(layers(x) for x in v.values())
        return layers(v)

    def __contains__(self, value: object) -> bool:
        if not isinstance(value, dict) or not set(value) <= set(self.keys):
            return False
        return all(self._net_arch_ok(v) if k == "net_arch" else v in self.keys[k] for k, v in value.items())

    def describe(self) -> str:
        return f"a JSON object with keys among {sorted(self.keys)} (net_arch: layer widths in 1 .. 4096)"


def _model_parameters() -> dict[str, dict[str, Any]]:
    gamma, batch = float_range(0.0, 1.0, lo_open=True), int_range(1, 2**20)
    # a constant, or the RL Zoo's "lin_<initial>": annealed linearly to 0 over the run (see learning_rate_value)
    rate = float_range(0.0, 1.0, lo_open=True)
    lr = _Either(rate, prefixes=(LINEAR_PREFIX,), prefixed=rate)
    coef = float_range(0.0, 100.0)
    common = {"learning_rate": lr, "gamma": gamma, "batch_size": batch, "stats_window_size": int_range(1, 10**6),
              "use_sde": _Bool(), "sde_sample_freq": int_range(-1, 10**6)}  # fmt: skip
    off_policy = {"buffer_size": int_range(1, 10**8), "learning_starts": int_range(0, 10**9),
                  "tau": float_range(0.0, 1.0, lo_open=True), "train_freq": int_range(1, 10**6),
                  "gradient_steps": int_range(1, 10**6, special={-1: "as many as env steps"}),
                  "n_steps": int_range(1, 1000), "action_noise_std": float_range(0.0, 10.0)}  # fmt: skip
    on_policy = {**common, "n_steps": int_range(2, 2**20), "n_epochs": int_range(1, 1000),
                 "gae_lambda": float_range(0.0, 1.0), "clip_range": float_range(0.0, 10.0, lo_open=True),
                 "clip_range_vf": _Either(float_range(0.0, 10.0, lo_open=True), literals=(None,)),
                 "normalize_advantage": _Bool(), "ent_coef": coef, "vf_coef": coef,
                 "max_grad_norm": float_range(0.0, 1e3, lo_open=True),
                 "target_kl": _Either(float_range(0.0, 10.0, lo_open=True), literals=(None,))}  # fmt: skip
    return {
        "ppo": {**on_policy, "policy_kwargs": _PolicyKwargs("ppo")},
        # RecurrentPPO's constructor takes PPO's arguments (sb3_contrib.ppo_recurrent.RecurrentPPO)
        "recurrent_ppo": {**on_policy, "policy_kwargs": _PolicyKwargs("recurrent_ppo")},
        "sac": {**common, **off_policy,
                "ent_coef": _Either(float_range(0.0, 100.0, lo_open=True), literals=("auto",), prefixes=("auto_",)),
                "target_update_interval": int_range(1, 10**6),
                "target_entropy": _Either(float_range(-1e3, 1e3), literals=("auto",)),
                "use_sde_at_warmup": _Bool(), "policy_kwargs": _PolicyKwargs("sac")},
        "td3": {**{k: v for k, v in common.items() if k not in ("use_sde", "sde_sample_freq")}, **off_policy,
                "policy_delay": int_range(1, 1000), "target_policy_noise": float_range(0.0, 10.0),
                "target_noise_clip": float_range(0.0, 10.0), "policy_kwargs": _PolicyKwargs("td3")},
    }  # fmt: skip


#: ``algo -> {hyperparameter: valid values}``: the SB3 constructor arguments ``--set`` may change (plus
#: ``action_noise_std``, this package's Gaussian exploration noise of SAC/TD3 in action units). Each value
#: specification has ``value in spec`` and ``spec.describe()``.
MODEL_PARAMETERS: dict[str, dict[str, Any]] = _model_parameters()


def parse_value(text: str) -> Any:
    """A ``--set`` value: JSON (``3e-4``, ``true``, ``[64, 64]``, ``"auto"``), else the text itself (``auto``)."""
    try:
        return json.loads(text)
    except json.JSONDecodeError:
        return text


def parse_override(text: str, algo: str | None = None) -> tuple[str, Any]:
    """``"KEY=VALUE"`` -> ``(key, value)``, checked against :data:`MODEL_PARAMETERS`.

    Parameters
    ----------
    text : str
        ``KEY=VALUE`` with a JSON value.
    algo : str, optional
        Check for this algorithm; without it, the key must belong to one algorithm at least
        and the value must be valid for one of them (the command line parses ``--set`` before
        it knows ``--algo``).

    Raises
    ------
    SosmcError
        For a malformed item, an unknown key (the message lists the valid ones) or a value out of range.
    """
    key, sep, raw = text.partition("=")
    key = key.strip()
    if not sep or not key:
        raise SosmcError(f"expected KEY=VALUE, got {text!r}")
    return key, _check_value(key, parse_value(raw), algo)


def _check_value(key: str, value: Any, algo: str | None) -> Any:
    algos = list(ALGOS) if algo is None else [algo]
    if algo is not None and algo not in MODEL_PARAMETERS:
        raise SosmcError(f"Unknown algorithm {algo!r}. Available: {list(ALGOS)}")
    specs = {a: MODEL_PARAMETERS[a][key] for a in algos if key in MODEL_PARAMETERS[a]}
    if not specs:
        valid = sorted({k for a in algos for k in MODEL_PARAMETERS[a]})
        of = "" if algo is None else f" for {algo}"
        raise SosmcError(f"unknown hyperparameter {key!r}{of}. Available: {valid}")
    if not any(value in spec for spec in specs.values()):
        texts = {a: spec.describe() for a, spec in specs.items()}
        what = next(iter(texts.values())) if len(set(texts.values())) == 1 else \
            " or ".join(f"{t} ({a})" for a, t in texts.items())  # fmt: skip
        raise SosmcError(f"{key} must be {what}, got {value!r}")
    return value


def check_override(text: str) -> str:
    """``text`` if it is a valid ``KEY=VALUE`` for some algorithm (an argparse type; see :func:`parse_override`)."""
    parse_override(text)
    return text


def check_grid_axis(text: str) -> str:
    """``text`` if it is a valid ``KEY=V1,V2,...`` sweep axis (each value checked as in :func:`parse_override`)."""
    key, sep, raw = text.partition("=")
    values = [v for v in raw.split(",") if v.strip()]
    if not sep or not key.strip() or not values:
        raise SosmcError(f"expected KEY=V1,V2,... with at least one value, got {text!r}")
    for v in values:
        _check_value(key.strip(), parse_value(v), None)
    return text

