"""An agent's task: the wrappers of its metadata on an env, and the task of a plain SB3 model from its spaces."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import gymnasium as gym

from ...errors import SosmcError
from .metadata import residual_observation


def wrap_for_task(env: gym.Env, wrappers: dict[str, Any], base_alpha: float | None = None) -> gym.Env:
    """Add the wrappers described by a metadata ``"wrappers"`` entry to an RTRobot env.

    Parameters
    ----------
    env : gym.Env
        An RTRobot environment (possibly wrapped already).
    wrappers : dict
        ``{"residual": {"base": name, "base_kwargs": {...}, "scale": [N, N m]}}`` for a residual
        agent (with ``"observation"`` one of :data:`~sosmc_gym.envs.wrappers.INVARIANT_OBSERVATIONS` beside
        ``"residual"``: the invariant residual observation, :class:`ResidualAction`'s ``observation``; absent:
        ``"full"``; and ``"history": K``:
        the memory of the last K samples appended, :class:`ResidualAction`'s ``history``; absent: 0), or
        ``{"residual": None}`` for a direct agent (then :class:`ScaledObservation`);
        ``{"residual": None, "observation": "raw"}`` for a direct agent on the env's own
        observations (a plain SB3 or RL Zoo model of ``RTRobot-v0``: no wrapper).
    base_alpha : float, optional
        Overrides the base controller's ``alpha`` of a residual agent [1].
    """
    from ...envs.wrappers import ResidualAction, ScaledObservation

    res = wrappers.get("residual")
    raw = res is None and wrappers.get("observation", "scaled") == "raw"
    observation = residual_observation(wrappers)
    e: Any = env
    while isinstance(e, gym.Wrapper):  # already wrapped: leave it (after checking it matches)
        if isinstance(e, (ResidualAction, ScaledObservation)):
            if raw:
                raise SosmcError(f"env is already wrapped with a {type(e).__name__}, but the agent acts on the "
                                 "RTRobot env's own observations")
            if isinstance(e, ResidualAction) != (res is not None):
                want = "a ResidualAction" if res is not None else "a ScaledObservation (direct agent)"
                raise SosmcError(f"env is already wrapped with a {type(e).__name__}, but the agent needs {want}")
            if isinstance(e, ResidualAction) and e.observation_kind != observation:
                raise SosmcError(f"env is already wrapped with a ResidualAction of the {e.observation_kind!r} "
                                 f"observation, but the agent acts on the {observation!r} one")
            if isinstance(e, ResidualAction) and e.history != int(wrappers.get("history", 0)):
                raise SosmcError(f"env is already wrapped with a ResidualAction of history {e.history}, but the "
                                 f"agent acts on history {int(wrappers.get('history', 0))}")
            if base_alpha is not None and isinstance(e, ResidualAction) and e.base_alpha != base_alpha:
                e.set_base_alpha(base_alpha)
            return env
        e = e.env
    if raw:
        return env
    if res is None:
        return ScaledObservation(env)
    kw = dict(res.get("base_kwargs", {}))
    if base_alpha is not None:
        kw["alpha"] = float(base_alpha)
    history = {"history": int(wrappers["history"])} if wrappers.get("history") else {}
    return ResidualAction(env, base=res["base"], scale=tuple(res["scale"]), observation=observation, **history, **kw)


def check_spaces(model: Any, metadata: dict[str, Any], source: str | Path) -> None:
    """The model's observation and action shapes must be the ones of its task's wrapped env."""
    from ...envs.wrappers import (
        INVARIANT_OBSERVATIONS,
        N_HISTORY_ENTRIES,
        N_INVARIANT_OBS,
        N_RESIDUAL_OBS,
        SCALED_OBS_NAMES,
    )
    from ...sim.kernel import N_OBS

    residual = metadata["wrappers"]["residual"] is not None
    raw = not residual and metadata["wrappers"].get("observation", "scaled") == "raw"
    if residual:
        invariant = residual_observation(metadata["wrappers"]) in INVARIANT_OBSERVATIONS
        memory = int(metadata["wrappers"].get("history", 0)) * N_HISTORY_ENTRIES
        want_obs = ((N_INVARIANT_OBS if invariant else N_RESIDUAL_OBS) + memory,)
    else:
        want_obs = (N_OBS,) if raw else (len(SCALED_OBS_NAMES),)
    got_obs = tuple(getattr(getattr(model, "observation_space", None), "shape", None) or ())
    got_act = tuple(getattr(getattr(model, "action_space", None), "shape", None) or ())
    if got_obs != want_obs or got_act != (2,):
        task = "residual" if residual else "direct"
        raise SosmcError(f"{source}: the model's spaces (observation {got_obs}, action {got_act}) do not fit a "
                         f"{task} agent of this env (observation {want_obs}, action (2,))")


def rtrobot_env_ids() -> list[str]:
    """The registered Gymnasium ids of this package (entry points in :mod:`sosmc_gym`), sorted."""
    out = []
    for env_id, spec in gym.registry.items():
        ep = spec.entry_point
        module = ep.split(":", 1)[0] if isinstance(ep, str) else getattr(ep, "__module__", "")
        if module == "sosmc_gym" or module.startswith("sosmc_gym."):
            out.append(env_id)
    return sorted(out)


def check_env_id(env_id: str) -> str:
    """``env_id`` if it is one of :func:`rtrobot_env_ids`, else :class:`SosmcError` naming it and the known ids."""
    known = rtrobot_env_ids()
    if env_id not in known:
        raise SosmcError(f"unknown env id {env_id!r}: this package registers {known}")
    return env_id


def _controller_name(ctrl: Any) -> str | None:
    from ...controllers import AdaptiveSOSMC, ComputedTorquePD, Kelly

    if isinstance(ctrl, AdaptiveSOSMC):
        return "sosmc_modified" if ctrl.modified else "sosmc"
    if isinstance(ctrl, Kelly):
        return "kelly"
    if isinstance(ctrl, ComputedTorquePD):
        return "pd"
    return None


def env_task(env_id: str) -> tuple[dict[str, Any], tuple[int, ...], tuple[int, ...]]:
    """The task of a registered id: ``(wrappers, observation shape, action shape)``.

    ``wrappers`` is a metadata ``"wrappers"`` entry (:func:`wrap_for_task`): the residual wrapper with its
    base controller (name, ``gamma``, ``alpha``) and scale when the id's env has one, the scaled observation
    of a direct agent, or ``{"residual": None, "observation": "raw"}`` for the env's own observations. The
    env is made (not reset) and closed; the plant and path are the evaluation's, not the id's.
    """
    from ...envs.wrappers import ResidualAction, ScaledObservation

    check_env_id(env_id)
    env = gym.make(env_id, disable_env_checker=True)
    try:
        obs_shape = tuple(env.observation_space.shape or ())
        act_shape = tuple(env.action_space.shape or ())
        e: Any = env
        wrappers: dict[str, Any] = {"residual": None, "observation": "raw"}
        while isinstance(e, gym.Wrapper):
            if isinstance(e, ResidualAction):
                ctrl = e.base_controller
                name = _controller_name(ctrl)
                if name is None:
                    raise SosmcError(f"{env_id}: its base controller {type(ctrl).__name__} has no name in the "
                                     "leaderboard's tasks")
                kw = {"alpha": float(ctrl.alpha)} | ({"gamma": float(ctrl.gamma)} if name != "pd" else {})
                wrappers = {"residual": {"base": name, "base_kwargs": kw, "scale": list(e.scale)}}
                if e.observation_kind != "full":
                    wrappers["observation"] = e.observation_kind
                break
            if isinstance(e, ScaledObservation):
                wrappers = {"residual": None, "observation": "scaled"}
                break
            e = e.env
    finally:
        env.close()
    return wrappers, obs_shape, act_shape


def task_variants(env_id: str) -> list[tuple[dict[str, Any], tuple[int, ...], tuple[int, ...]]]:
    """The tasks a model of ``env_id`` may act in: :func:`env_task`'s, for a direct id with its own
    observations also the scaled observation (:class:`~sosmc_gym.envs.wrappers.ScaledObservation`, what the
    package's direct agents and its RL Zoo files, ``env_wrapper``, train on), and for a residual id on the full
    observation also the invariant one (``observation="invariant"``, 21 features: no other task has that shape)."""
    from ...envs.wrappers import N_INVARIANT_OBS, ScaledObservation

    wrappers, obs, act = env_task(env_id)
    out = [(wrappers, obs, act)]
    if wrappers.get("residual") is not None and residual_observation(wrappers) == "full":
        out.append(({**wrappers, "observation": "invariant"}, (N_INVARIANT_OBS,), act))
    if wrappers == {"residual": None, "observation": "raw"}:
        env = ScaledObservation(gym.make(env_id, disable_env_checker=True))
        try:
            out.append(({"residual": None, "observation": "scaled"}, tuple(env.observation_space.shape or ()),
                        tuple(env.action_space.shape or ())))  # fmt: skip
        finally:
            env.close()
    return out


def _task_text(wrappers: dict[str, Any]) -> str:
    res = wrappers.get("residual")
    if res is None:
        return f"direct ({wrappers.get('observation', 'scaled')} observation)"
    return f"residual on {res['base']} {res.get('base_kwargs', {})} ({residual_observation(wrappers)} observation)"


def infer_task(model: Any, source: str | Path, env_id: str | None = None) -> tuple[str, dict[str, Any]]:
    """The registered id and task (``wrappers``) a plain SB3 model acts in, from its spaces or ``env_id``.

    With ``env_id`` the model's spaces must be that id's. Without it, every id of :func:`rtrobot_env_ids`
    whose spaces are the model's is a candidate; ids of one task (``RTRobot-v0`` and ``RTRobotRigid-v0``:
    the plant is the evaluation's) count once. None or several tasks raise.

    Raises
    ------
    SosmcError
        An unknown ``env_id``; spaces that fit no id or not ``env_id``'s; spaces that fit ids of different
        tasks (give ``--env``). One line naming the file, the shapes and the ids.
    """
    got_obs = tuple(getattr(getattr(model, "observation_space", None), "shape", None) or ())
    got_act = tuple(getattr(getattr(model, "action_space", None), "shape", None) or ())
    if env_id is not None:
        variants = task_variants(env_id)
        for wrappers, obs, act in variants:
            if (obs, act) == (got_obs, got_act):
                return env_id, wrappers
        want = " or ".join(f"observation {obs}, action {act}" for _, obs, act in variants)
        raise SosmcError(f"{source}: the model's spaces (observation {got_obs}, action {got_act}) are not "
                         f"those of {env_id} ({want}): trained on another env?")
    tasks: dict[str, list[str]] = {}
    found: dict[str, dict[str, Any]] = {}
    shapes = []
    for eid in rtrobot_env_ids():
        for wrappers, obs, act in task_variants(eid):
            shapes.append(f"{eid} {obs}")
            if (obs, act) == (got_obs, got_act):
                key = json.dumps(wrappers, sort_keys=True)
                tasks.setdefault(key, []).append(eid)
                found[key] = wrappers
    if not tasks:
        raise SosmcError(f"{source}: the model's spaces (observation {got_obs}, action {got_act}) fit no env of "
                         f"this package (observations: {', '.join(shapes)}; actions (2,))")
    if len(tasks) > 1:
        which = "; ".join(f"{' or '.join(ids)}: {_task_text(found[k])}" for k, ids in tasks.items())
        raise SosmcError(f"{source}: the model's observation {got_obs} fits envs of different tasks ({which}): "
                         "name the one it was trained on with --env ID")
    key, ids = next(iter(tasks.items()))
    return ids[0], found[key]
