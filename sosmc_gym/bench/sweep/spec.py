"""What a sweep trains: algorithms x base controllers x hyperparameter and context grid x seeds.

A :class:`SweepSpec` is plain data; :meth:`SweepSpec.trials` expands it into one
:class:`TrialConfig` per trained agent, in a fixed order, and :meth:`SweepSpec.groups` names
the configurations whose seeds are aggregated together (every key but the seed).

A sweep may have a *base context* (``SweepSpec(context=...)``, ``sosmc-gym sweep --context FILE.json``):
the task every trial trains on (and is evaluated on, besides the suite). A grid axis whose key names a
context feature (a dotted name of :meth:`~sosmc_gym.sim.context.Context.replace`: ``"delay"``,
``"friction_r.F_v"``, ``"motor_phi.tau_e"``, ``"alpha"``, ...; :func:`is_context_axis`) varies that
feature around the base; every other key is a model hyperparameter, as before.
"""

from __future__ import annotations

import itertools
import json
import math
from dataclasses import dataclass, field, fields
from typing import Any

from ...errors import SosmcError
from ...policies.agents import ALGOS
from ...sim.context import (
    DERIVED_FEATURES,
    MAX_CONTEXT_FILE_BYTES,
    PATH_KINDS,
    Context,
    feature_names,
    read_context_file,
)

#: Base controllers of the residual task; ``"none"`` trains a direct agent.
RESIDUALS = ("sosmc", "sosmc_modified", "kelly", "pd", "none")


def _check_int(name: str, value: Any, minimum: int) -> None:
    if isinstance(value, bool) or not isinstance(value, int) or value < minimum:
        raise SosmcError(f"{name} must be an integer >= {minimum}, got {value!r}")


def _json_value(text: str) -> Any:
    try:
        return json.loads(text)
    except json.JSONDecodeError:
        return text


def parse_assignment(text: str) -> tuple[str, Any]:
    """``"key=value"`` -> ``(key, value)`` with a JSON value (``"lr=3e-4"`` -> ``("lr", 0.0003)``)."""
    if "=" not in text:
        raise SosmcError(f"expected KEY=VALUE, got {text!r}")
    key, value = text.split("=", 1)
    if not key.strip():
        raise SosmcError(f"empty key in {text!r}")
    return key.strip(), _json_value(value)


def parse_grid_axis(text: str) -> tuple[str, tuple[Any, ...]]:
    """``"key=v1,v2,..."`` -> ``(key, (v1, v2, ...))`` with JSON values.

    Raises
    ------
    SosmcError
        No ``=``, an empty key, no value, or an empty value (``lr=1e-4,``: a stray comma is not dropped).
    """
    if "=" not in text:
        raise SosmcError(f"expected KEY=V1,V2,..., got {text!r}")
    key, values = text.split("=", 1)
    if not key.strip() or not values.strip():
        raise SosmcError(f"a grid axis needs a key and at least one value, got {text!r}")
    parts = values.split(",")
    empty = [i for i, v in enumerate(parts, 1) if not v.strip()]
    if empty:
        raise SosmcError(f"grid axis {text!r}: value {empty[0]} of {len(parts)} is empty (a stray comma?); "
                         "give KEY=V1,V2,... without empty values")
    return key.strip(), tuple(_json_value(v) for v in parts)


#: Largest context file :func:`read_context_file` reads [bytes] (a context's JSON is about 2 kB).
MAX_CONTEXT_FILE = MAX_CONTEXT_FILE_BYTES  # the one context-file reader is sim.context.read_context_file


def _context_names() -> frozenset[str]:
    names = {n for kind in PATH_KINDS for n in feature_names(kind)}
    return frozenset(names | set(DERIVED_FEATURES))


#: Every context feature name (stored, of every path kind, and derived): the keys :func:`is_context_axis` knows.
CONTEXT_FEATURE_NAMES: frozenset[str] = _context_names()


def is_context_axis(key: str) -> bool:
    """Whether a grid key names a context feature (a known feature, or any dotted name: hyperparameters have
    no dots, so ``"friction_r.Fv"`` is a misspelt feature, refused by :meth:`Context.replace`)."""
    return key in CONTEXT_FEATURE_NAMES or "." in key


def check_context_features(base: Context, features: Any, what: str) -> Context:
    """``base`` with ``features`` (a mapping of context feature -> value) replaced; errors name ``what``.

    Raises
    ------
    SosmcError
        For an unknown feature (the message lists the valid ones) or an invalid value.
    TypeError
        For a value of the wrong type.
    """
    try:
        return base.with_features(dict(features))
    except SosmcError as e:
        raise SosmcError(f"{what}: {e}") from None
    except TypeError as e:
        raise TypeError(f"{what}: {e}") from None


@dataclass(frozen=True)
class TrialConfig:
    """One trained agent of a sweep.

    Parameters
    ----------
    algo : str
        SB3 algorithm (:data:`ALGOS`).
    residual : str
        Base controller in the loop, or ``"none"`` (:data:`RESIDUALS`).
    seed : int
        Seed of the model, the envs and torch.
    overrides : tuple of (str, object)
        Model hyperparameters set with ``sosmc_gym.baselines.train --set key=value`` (sorted by key).
    context : tuple of (str, object)
        Context features of this trial (the values of the sweep's context axes, sorted by name), applied to the
        sweep's base context (:meth:`SweepSpec.trial_context`).
    """

    algo: str
    residual: str
    seed: int
    overrides: tuple[tuple[str, Any], ...] = ()
    context: tuple[tuple[str, Any], ...] = ()

    @property
    def group(self) -> str:
        """The configuration without the seed: ``"ppo/sosmc"``, ``"ppo/sosmc/learning_rate=0.0001"``, or with
        context axes ``"ppo/sosmc/learning_rate=0.0001/delay=1"`` (hyperparameters first)."""
        parts = [self.algo, self.residual] + [f"{k}={json.dumps(v)}" for k, v in (*self.overrides, *self.context)]
        return "/".join(parts)

    @property
    def name(self) -> str:
        """``"<group>/seed=<seed>"`` (unique within a sweep)."""
        return f"{self.group}/seed={self.seed}"

    def to_dict(self) -> dict[str, Any]:
        """JSON-friendly form (the Tune ``config`` of the trial); ``"context"`` only when the trial has some."""
        d: dict[str, Any] = {"algo": self.algo, "residual": self.residual, "seed": self.seed,
                             "overrides": [[k, v] for k, v in self.overrides]}  # fmt: skip
        if self.context:
            d["context"] = [[k, v] for k, v in self.context]
        return d

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> TrialConfig:
        """Inverse of :meth:`to_dict`."""
        return cls(str(d["algo"]), str(d["residual"]), int(d["seed"]),
                   tuple((str(k), v) for k, v in d.get("overrides", ())),
                   tuple((str(k), v) for k, v in d.get("context", ())))  # fmt: skip


@dataclass(frozen=True)
class SweepSpec:
    """A multi-seed x algorithm x configuration training sweep.

    Parameters
    ----------
    algos : tuple of str
        Algorithms to train (:data:`ALGOS`).
    residuals : tuple of str
        Base controllers of the residual task; ``"none"`` for a direct agent (:data:`RESIDUALS`).
    seeds : tuple of int
        Seeds; each configuration is trained once per seed.
    timesteps : int
        Training environment steps of every trial.
    chunks : int
        Reports per trial: training is split into ``chunks`` equal parts, each followed by
        an evaluation on the suite and a checkpoint (the resume granularity).
    grid : tuple of (str, tuple)
        Axes ``(key, values)``; every combination is a configuration. A key naming a context feature
        (:func:`is_context_axis`) varies that feature of the base context; any other key is a model
        hyperparameter.
    fixed : tuple of (str, object)
        Hyperparameters set in every trial (``--set key=value``).
    n_envs : int, optional
        Parallel training envs per trial (default: the hyperparameter table's).
    randomize : bool
        Domain randomization during training.
    scenarios : tuple of str, optional
        Leaderboard suite entries every trial is evaluated on (default: the whole suite).
    context : Context, optional
        Base context: the task every trial trains on (``sosmc_gym.baselines.train --context``) and is evaluated
        on besides the suite, with the trial's context axes applied. None (the default) and no context axes:
        the trainer's own task, as before contexts. Not with ``randomize`` (domain randomization draws its
        plants around the default task).
    """

    algos: tuple[str, ...] = ("ppo",)
    residuals: tuple[str, ...] = ("sosmc",)
    seeds: tuple[int, ...] = (0, 1, 2)
    timesteps: int = 100_000
    chunks: int = 4
    grid: tuple[tuple[str, tuple[Any, ...]], ...] = ()
    fixed: tuple[tuple[str, Any], ...] = ()
    n_envs: int | None = None
    randomize: bool = False
    scenarios: tuple[str, ...] | None = field(default=None)
    context: Context | None = None

    def __post_init__(self) -> None:
        for label, values, allowed in (("algos", self.algos, ALGOS), ("residuals", self.residuals, RESIDUALS)):
            if not values:
                raise SosmcError(f"a sweep needs at least one entry in {label}")
            bad = [v for v in values if v not in allowed]
            if bad:
                raise SosmcError(f"Unknown {label[:-1]} {bad[0]!r}. Available: {list(allowed)}")
        if not self.seeds:
            raise SosmcError("a sweep needs at least one seed")
        for s in self.seeds:
            _check_int("seed", s, 0)
        if len(set(self.seeds)) != len(self.seeds):
            raise SosmcError(f"seeds must be distinct, got {list(self.seeds)}")
        _check_int("timesteps", self.timesteps, 1)
        _check_int("chunks", self.chunks, 1)
        if self.chunks > self.timesteps:
            raise SosmcError(f"chunks ({self.chunks}) cannot exceed timesteps ({self.timesteps})")
        if self.n_envs is not None:
            _check_int("n_envs", self.n_envs, 1)
        keys = [k for k, _ in self.grid] + [k for k, _ in self.fixed]
        dupes = sorted({k for k in keys if keys.count(k) > 1})
        if dupes:
            raise SosmcError(f"hyperparameters set twice (grid and/or fixed): {dupes}")
        for k, vals in self.grid:
            if not vals:
                raise SosmcError(f"grid axis {k!r} has no values")
        ctx_fixed = [k for k, _ in self.fixed if is_context_axis(k)]
        if ctx_fixed:
            raise SosmcError(f"fixed sets hyperparameters only; set the context features {ctx_fixed} in the base "
                             "context (context=, --context FILE.json) or give them as grid axes")  # fmt: skip
        if self.context is not None:
            if not isinstance(self.context, Context):
                raise TypeError(f"context must be a sosmc_gym.sim.context.Context, got {type(self.context).__name__}")
            self.context.to_dict()  # a custom path cannot be stored with the results: SosmcError
        if self.has_context and self.randomize:
            raise SosmcError("a base context or context axes cannot be combined with randomize (domain "
                             "randomization draws its plants around the default task)")  # fmt: skip
        base = self.base_context()
        for k, vals in self.context_axes():
            for v in vals:
                check_context_features(base, {k: v}, f"grid axis {k!r}")
        for combo in self._context_combos():
            check_context_features(base, dict(combo), f"context axes {dict(combo)}")
        if self.scenarios is not None:
            from ..scenarios import SCENARIOS

            if not self.scenarios:
                raise SosmcError("scenarios must be None (the whole suite) or a non-empty list")
            bad = [s for s in self.scenarios if s not in SCENARIOS]
            if bad:
                raise SosmcError(f"Unknown scenario {bad[0]!r}. Available: {list(SCENARIOS)}")

    def chunk_targets(self) -> list[int]:
        """Cumulative timesteps at the end of each chunk (the last equals ``timesteps``)."""
        return [math.ceil(self.timesteps * (i + 1) / self.chunks) for i in range(self.chunks)]

    def hyperparameter_axes(self) -> list[tuple[str, tuple[Any, ...]]]:
        """The axes of :attr:`grid` that are model hyperparameters."""
        return [(k, v) for k, v in self.grid if not is_context_axis(k)]

    def context_axes(self) -> list[tuple[str, tuple[Any, ...]]]:
        """The axes of :attr:`grid` that are context features (:func:`is_context_axis`)."""
        return [(k, v) for k, v in self.grid if is_context_axis(k)]

    @property
    def has_context(self) -> bool:
        """Whether the trials get a context (a base context or a context axis)."""
        return self.context is not None or bool(self.context_axes())

    def base_context(self) -> Context:
        """The base context (``Context()``, the benchmark task, when :attr:`context` is None)."""
        return Context() if self.context is None else self.context

    def trial_context(self, trial: TrialConfig) -> Context | None:
        """The task ``trial`` trains on: the base context with its context features; None without any
        (:attr:`has_context` False: the trainer's own task)."""
        if not self.has_context:
            return None
        return check_context_features(self.base_context(), dict(trial.context), f"trial {trial.name}")

    def _context_combos(self) -> list[tuple[tuple[str, Any], ...]]:
        axes = self.context_axes()
        combos = itertools.product(*(vals for _, vals in axes)) if axes else [()]
        return [tuple(sorted(zip((k for k, _ in axes), combo, strict=True))) for combo in combos]

    def overrides(self) -> list[tuple[tuple[str, Any], ...]]:
        """Every hyperparameter combination of :attr:`grid`, with :attr:`fixed` added, sorted by key."""
        axes = self.hyperparameter_axes()
        keys = [k for k, _ in axes]
        combos = itertools.product(*(vals for _, vals in axes)) if axes else [()]
        out = []
        for combo in combos:
            d = dict(self.fixed)
            d.update(zip(keys, combo, strict=True))
            out.append(tuple(sorted(d.items())))
        return out

    def trials(self) -> list[TrialConfig]:
        """One :class:`TrialConfig` per (algo, residual, hyperparameters, context features, seed), seeds
        innermost."""
        return [
            TrialConfig(a, r, s, o, c)
            for a in self.algos
            for r in self.residuals
            for o in self.overrides()
            for c in self._context_combos()
            for s in self.seeds
        ]

    def groups(self) -> list[str]:
        """The configurations (trial groups over seeds), in trial order."""
        return list(dict.fromkeys(t.group for t in self.trials()))

    def scenario_names(self) -> list[str]:
        """The suite entries the trials are evaluated on."""
        from ..scenarios import SCENARIOS

        return list(SCENARIOS) if self.scenarios is None else list(self.scenarios)

    def to_dict(self) -> dict[str, Any]:
        """JSON-friendly form (stored with the results); ``"context"`` (``Context.to_dict``) only when set."""
        d = {f.name: getattr(self, f.name) for f in fields(self) if f.name != "context"}
        d["algos"], d["residuals"], d["seeds"] = list(self.algos), list(self.residuals), list(self.seeds)
        d["scenarios"] = None if self.scenarios is None else list(self.scenarios)
        d["grid"] = [[k, list(v)] for k, v in self.grid]
        d["fixed"] = [[k, v] for k, v in self.fixed]
        if self.context is not None:
            d["context"] = self.context.to_dict()
        return d

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> SweepSpec:
        """Inverse of :meth:`to_dict`."""
        ctx = d.get("context")
        return cls(
            algos=tuple(d["algos"]), residuals=tuple(d["residuals"]), seeds=tuple(int(s) for s in d["seeds"]),
            timesteps=int(d["timesteps"]), chunks=int(d["chunks"]),
            grid=tuple((k, tuple(v)) for k, v in d.get("grid", ())),
            fixed=tuple((k, v) for k, v in d.get("fixed", ())),
            n_envs=d.get("n_envs"), randomize=bool(d.get("randomize", False)),
            scenarios=None if d.get("scenarios") is None else tuple(d["scenarios"]),
            context=None if ctx is None else Context.from_dict(ctx),
        )  # fmt: skip


__all__ = [
    "ALGOS",
    "CONTEXT_FEATURE_NAMES",
    "MAX_CONTEXT_FILE",
    "RESIDUALS",
    "SweepSpec",
    "TrialConfig",
    "check_context_features",
    "is_context_axis",
    "parse_assignment",
    "parse_grid_axis",
    "read_context_file",
]
