"""The policies the leaderboard ranks, as picklable specifications.

A :class:`PolicySpec` names a policy without holding it: :meth:`PolicySpec.build` makes a
fresh policy for one scenario, so every (policy, scenario) episode starts from the same state,
in this process or in a worker. Every model-based policy starts from the scenario's initial
estimate, its context's ``theta_hat0`` (``alpha * [15, 5, 25/3]`` for the suite, or wrong in one
component only): the reference controllers, the base controller of a residual agent and the
SOSMC of the re-learned ILC (:meth:`PolicySpec.build` says how each gets it).

The ranked set (:func:`default_policies`):

- the reference controllers of SPEC section 4: adaptive SOSMC with gamma in {0, 1, 10, 100},
  modified SOSMC (gamma = 100), Kelly (gamma = 100) and the computed-torque PD baseline,
  built by :func:`sosmc_gym.controllers.make_controller` with the scenario's ``theta_hat0``;
- the shipped ILC policy of :mod:`sosmc_gym.policies.ilc` (``sosmc_gym/policies/pretrained/ilc_sosmc.npz``: a
  feedforward learned offline over repeated trials on the nominal task on top of SOSMC, then
  frozen), the reference policy residual RL is compared with; its feedforward belongs to the
  nominal circle, so on other paths and plants it shows what a frozen ILC is worth there (its
  SOSMC keeps the estimate it learned: a frozen policy, it ignores the scenario's ``theta_hat0``);
- the tuned reference controllers (:data:`TUNED_POLICIES`, ``include_tuned``): "SOSMC tuned" and "modified
  SOSMC tuned", the gains of :mod:`sosmc_gym.bench.tuning`'s shipped records (tuned on suite 2.0's ``train``,
  selected on ``validation``, as the agents are; their exposure is declared so), built like the other
  reference controllers (their kwargs hold the gains as plain floats: :func:`reference_kwargs`);
- optionally (``include_ilc_relearn``, ``--ilc-relearn``) a yardstick that is not a one-shot
  policy: the ILC re-learned on each scenario's own task (another noise seed,
  :meth:`~sosmc_gym.policies.ilc.ILCPolicy.learn`'s default number of trials) before it is evaluated,
  i.e. what repetition of the very task buys;
- every shipped RL agent: the ``sosmc_gym/policies/pretrained/*.zip`` models listed, with their
  metadata, in ``sosmc_gym/policies/pretrained/MANIFEST.json`` and matching its SHA-256
  (:func:`sosmc_gym.policies.agents.list_shipped_agents`), when Stable-Baselines3 is installed.
  Agents that cannot be loaded are skipped, with the reason; so are listed files whose hash
  differs (refused, never unpickled) and model files the manifest does not list (ignored,
  never unpickled). A shipped agent's spec names it (``target`` = its bare name), and every
  process that builds it loads it through the manifest check again.

User policies (:func:`parse_user_policy`):

- ``module:attr``: ``attr`` is imported from ``module`` (with the working directory first on the import
  path: ``./mymodule.py`` is found). If it is a callable taking one required positional argument (not
  named ``theta_hat0`` or ``alpha``), it is the policy itself, ``obs -> action``: ``obs`` is
  ``RTRobot-v0``'s observation (14 float32 values, in the order of ``sosmc_gym.envs.env.OBS_NAMES``) and the
  action is in [-1, 1]^2 (the command ``u = action * u_max``). Otherwise it is a
  factory, called for every scenario to return a fresh policy: an object with SB3's
  ``predict(obs, state, episode_start, deterministic)`` or a callable ``obs -> action``. A
  factory with a ``theta_hat0`` parameter gets ``theta_hat0=<the scenario's estimate>`` (a tuple
  [kg, kg m, kg m^2]); one with an ``alpha`` parameter (or ``**kwargs``) gets
  ``alpha=<the scenario's alpha>`` too, and cannot be built (a failed run) for a scenario whose
  estimate is not a multiple of the nominal unless it also takes ``theta_hat0``.
- a path ending in ``.zip``: a Stable-Baselines3 model file. With its ``.json`` metadata
  beside it (as ``sosmc_gym.baselines.train`` writes), it is loaded by :func:`sosmc_gym.policies.agents.load_agent`
  with the wrappers it was trained with; otherwise (a plain SB3 or RL Zoo model) as the agent of the
  task its spaces name (``RTRobotResidual-v0``'s 26 observations: the residual task; ``RTRobot-v0``'s
  14: the env's own observations) or ``--env ID`` names, with the ``vecnormalize.pkl`` saved beside it
  (the Zoo's ``<env>_N/<env>/vecnormalize.pkl``, or in the zip's folder) applied to its observations (read as
  data only: an allow-list unpickler that cannot run code, :func:`sosmc_gym.policies.agents.read_vecnormalize`).
  :func:`parse_user_policy` loads it once up front, so a truncated or non-SB3 zip, or bad
  metadata, raises :class:`~sosmc_gym.errors.SosmcError` (naming the file and the problem)
  before any episode runs.

.. warning::
   Loading a Stable-Baselines3 model file unpickles Python objects: it can run arbitrary
   code. The leaderboard unpickles only the shipped models whose SHA-256 matches the manifest
   and the files you name with ``--policy``; never pass a file you do not trust. Likewise
   ``module:attr`` imports (runs) that module.
"""

from __future__ import annotations

import contextlib
import importlib
import importlib.util
import inspect
import os
import sys
from collections.abc import Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from ...errors import SosmcError, exception_text
from ..scenarios import Scenario

#: The policy every score is relative to (its score is 1 by construction).
REFERENCE_LABEL = "SOSMC gamma=100"

#: The reference controllers: (label, controller name, keyword arguments).
REFERENCE_POLICIES: tuple[tuple[str, str, dict[str, float]], ...] = (
    ("SOSMC gamma=0", "sosmc", {"gamma": 0.0}),
    ("SOSMC gamma=1", "sosmc", {"gamma": 1.0}),
    ("SOSMC gamma=10", "sosmc", {"gamma": 10.0}),
    (REFERENCE_LABEL, "sosmc", {"gamma": 100.0}),
    ("modified SOSMC gamma=100", "sosmc_modified", {"gamma": 100.0}),
    ("Kelly gamma=100", "kelly", {"gamma": 100.0}),
    ("computed-torque PD", "pd", {}),
)

#: The tuned reference controllers: (label, controller name); their gains are the shipped tuning records'
#: (:func:`sosmc_gym.bench.tuning.shipped_record`).
TUNED_POLICIES: tuple[tuple[str, str], ...] = (
    ("SOSMC tuned", "sosmc"),
    ("modified SOSMC tuned", "sosmc_modified"),
)

#: Kinds of :class:`PolicySpec`.
KINDS = ("reference", "ilc", "ilc_shipped", "agent", "callable", "sb3")

#: Relative cost of a task of each kind (0: the most expensive), the one order both suites' runners submit
#: their tasks in (:func:`submission_order`): the ILC re-learned per task first, then the network policies, a
#: user's callable, the frozen ILC, the reference controllers. It orders the work only: results come back in
#: plan order whatever order they finish in.
COST_RANK = {"ilc": 0, "agent": 1, "sb3": 1, "callable": 2, "ilc_shipped": 3, "reference": 4}


def submission_order(kinds: Sequence[str]) -> list[int]:
    """Indices of tasks whose policies are of ``kinds`` (in plan order), longest first (:data:`COST_RANK`; ties
    in plan order), so that no worker is left with a long task at the end."""
    return sorted(range(len(kinds)), key=lambda i: (COST_RANK.get(kinds[i], COST_RANK["callable"]), i))


@dataclass(frozen=True)
class PolicySpec:
    """A named, picklable recipe for a fresh policy.

    Parameters
    ----------
    label : str
        Name shown in the leaderboard (unique).
    kind : str
        One of :data:`KINDS`: ``"reference"`` (``target`` is a controller name),
        ``"ilc"`` (the :mod:`sosmc_gym.policies.ilc` policy re-learned per scenario),
        ``"ilc_shipped"`` (``target`` is the manifest name of the shipped ILC file), ``"agent"``
        (``target`` is a shipped agent's bare name or a user's model file, loaded by
        :func:`sosmc_gym.policies.agents.load_agent`), ``"callable"`` (``target`` is
        ``module:attr``), ``"sb3"`` (``target`` is a model file without metadata, a plain SB3 or RL
        Zoo model: :func:`sosmc_gym.policies.agents.load_sb3_artefact`).
    target : str
        What to build, see ``kind``.
    kwargs : tuple of (str, object)
        Extra keyword arguments of the controller (reference kind), e.g. ``gamma``; for kind ``"sb3"``,
        ``env_id``: the registered id whose task the model acts in.
    """

    label: str
    kind: str
    target: str = ""
    kwargs: tuple[tuple[str, Any], ...] = field(default_factory=tuple)

    def __post_init__(self) -> None:
        if self.kind not in KINDS:
            raise SosmcError(f"Unknown policy kind {self.kind!r}. Available: {list(KINDS)}")
        if not self.label:
            raise SosmcError("a policy needs a non-empty label")

    def describe(self) -> dict[str, Any]:
        """JSON-friendly description (for the result files)."""
        return {"label": self.label, "kind": self.kind, "target": self.target, "kwargs": dict(self.kwargs)}

    def build(self, scenario: Scenario) -> Any:
        """A fresh policy for ``scenario``, started from its context's initial estimate ``theta_hat0``.

        A reference controller gets ``theta_hat0`` (and ``alpha`` when the estimate is
        ``alpha * [15, 5, 25/3]``, as it is for the suite: the same gains bit for bit); a residual
        agent's base controller gets it through its ``base_kwargs`` (and ``base_alpha``); the
        re-learned ILC starts its warm start from it (``theta_hat_start``); a user factory as
        described in the module docstring. A direct agent, an SB3 model and the shipped
        (frozen) ILC have no estimate to set.

        Returns
        -------
        object
            Something :func:`sosmc_gym.evaluate` runs: a controller, an agent, an SB3 model
            or a callable ``obs -> action``.
        """
        alpha, theta_hat0 = scenario.alpha, scenario.theta_hat0
        if self.kind == "reference":
            from ...controllers import make_controller

            kw = reference_kwargs(self)
            return make_controller(self.target, alpha=1.0 if alpha is None else alpha, theta_hat0=theta_hat0, **kw)
        if self.kind == "ilc":
            return _build_ilc(scenario)
        if self.kind == "ilc_shipped":
            from ...policies.agents import shipped_file
            from ...policies.ilc import ILCPolicy

            return ILCPolicy.load(str(shipped_file(self.target)))  # checked against the manifest here too
        if self.kind == "agent":
            _single_thread_torch()

            # A residual agent's base controller starts from the scenario's estimate; a direct
            # agent has no model to initialize and ignores it.
            return _fresh_agent(self.target, alpha, theta_hat0)
        if self.kind == "sb3":
            _single_thread_torch()
            return _fresh_agent(self.target, alpha, theta_hat0, env_id=dict(self.kwargs).get("env_id"), plain=True)
        obj = resolve_callable(self.target)
        return _instantiate(obj, alpha, theta_hat0)


# ---------------------------------------------------------------------------
# the reference set, ILC and the shipped agents


def reference_specs() -> list[PolicySpec]:
    """The reference controllers of :data:`REFERENCE_POLICIES`."""
    return [PolicySpec(label, "reference", name, tuple(sorted(kw.items()))) for label, name, kw in REFERENCE_POLICIES]


def reference_kwargs(spec: PolicySpec) -> dict[str, Any]:
    """:func:`~sosmc_gym.controllers.make_controller` keyword arguments of a reference spec: its ``kwargs``, with
    gain fields given as plain floats (``K_p=(r, phi)``, ...: a tuned controller) made one ``GainParams``."""
    from ..tuning.space import controller_kwargs

    return controller_kwargs(dict(spec.kwargs))


def tuned_specs() -> tuple[list[PolicySpec], list[dict[str, str]]]:
    """The tuned reference controllers of :data:`TUNED_POLICIES` (their shipped records' chosen gains), and skip
    records for those whose record cannot be read."""
    from ..tuning import chosen_kwargs, shipped_record

    specs, skipped = [], []
    for label, name in TUNED_POLICIES:
        try:
            kw = chosen_kwargs(shipped_record(name))
        except (SosmcError, OSError) as exc:
            skipped.append({"label": label, "reason": exception_text(exc)})
            continue
        specs.append(PolicySpec(label, "reference", name, tuple(sorted(kw.items()))))
    return specs, skipped


def reference_exposure(spec: PolicySpec) -> dict[str, list[str]] | None:
    """The declared exposure (``trained_on``, ``selected_on``) of a tuned reference controller; None for the
    others (nothing learned). A spec is the tuned one when its label, controller and gains are a shipped
    record's."""
    if spec.kind != "reference" or spec.label not in dict(TUNED_POLICIES):
        return None
    from ..tuning import shipped_record

    try:
        record = shipped_record(spec.target)
    except (SosmcError, OSError):
        return None
    if record.get("label") != spec.label:
        return None
    decl = record.get("exposure") or {}
    return {"trained_on": list(decl.get("trained_on", [])), "selected_on": list(decl.get("selected_on", []))}


def _module_available(name: str) -> bool:
    try:
        return importlib.util.find_spec(name) is not None
    except (ImportError, ValueError):
        return False


#: Offset of the ILC learning trials' env seed from the scenario's evaluation seed, so that
#: with measurement noise the frozen feedforward never saw the evaluated noise realization.
ILC_SEED_OFFSET = 1000


def _build_ilc(scenario: Scenario, n_trials: int | None = None) -> Any:
    """The ILC policy after learning on ``scenario``'s own task, then frozen.

    ILC learns a feedforward for one repeated task (path, plant, horizon), so it practises on
    each scenario (env seed ``scenario.seed + ILC_SEED_OFFSET``) before its evaluation episode
    (seed ``scenario.seed``); the SOSMC in its loop (its warm start) starts from the scenario's
    ``theta_hat0``. ``n_trials`` None uses :meth:`sosmc_gym.policies.ilc.ILCPolicy.learn`'s default;
    0 skips learning.
    """
    from ...policies.ilc import ILCPolicy

    alpha = scenario.alpha
    policy = ILCPolicy(alpha=1.0 if alpha is None else alpha, theta_hat_start=scenario.theta_hat0)
    if n_trials is None:
        policy.learn(env=scenario.make_env(), seed=scenario.seed + ILC_SEED_OFFSET)
    elif n_trials > 0:
        policy.learn(env=scenario.make_env(), n_trials=n_trials, seed=scenario.seed + ILC_SEED_OFFSET)
    return policy


#: Manifest name of the shipped, frozen ILC policy (in ``sosmc_gym/policies/pretrained/``).
SHIPPED_ILC = "ilc_sosmc.npz"


def shipped_ilc_specs() -> tuple[list[PolicySpec], list[dict[str, str]]]:
    """The shipped, frozen ILC policy (learned on the nominal task), else a skip record."""
    if not _module_available("sosmc_gym.policies.ilc"):
        why = "sosmc_gym.policies.ilc is not available in this installation"
        return [], [{"label": "ILC (shipped)", "reason": why}]
    try:
        from ...policies.agents import PRETRAINED_DIR, shipped_file
        from ...policies.ilc import ILCPolicy

        if not (PRETRAINED_DIR / SHIPPED_ILC).exists():
            raise SosmcError(f"{PRETRAINED_DIR / SHIPPED_ILC} not found (a source checkout ships it)")
        ILCPolicy.load(str(shipped_file(SHIPPED_ILC)))  # refused unless its SHA-256 matches the manifest
    except Exception as exc:  # any failure means: skip it and say why
        return [], [{"label": "ILC (shipped)", "reason": exception_text(exc)}]
    return [PolicySpec("ILC (shipped, nominal-trained, frozen)", "ilc_shipped", SHIPPED_ILC)], []


def ilc_specs() -> tuple[list[PolicySpec], list[dict[str, str]]]:
    """The ILC re-learned per scenario if :mod:`sosmc_gym.policies.ilc` is present, else a skip record."""
    if not _module_available("sosmc_gym.policies.ilc"):
        return [], [{"label": "ILC", "reason": "sosmc_gym.policies.ilc is not available in this installation"}]
    try:
        from ...policies.ilc import ILCPolicy

        if not callable(getattr(ILCPolicy, "learn", None)):
            raise SosmcError("ILCPolicy has no learn() method")
    except Exception as exc:  # any failure means: skip it and say why
        return [], [{"label": "ILC", "reason": f"could not build the ILC policy: {exception_text(exc)}"}]
    try:
        n_trials = inspect.signature(ILCPolicy.learn).parameters["n_trials"].default
    except (KeyError, TypeError, ValueError):
        n_trials = None
    label = "ILC re-learned per scenario" + ("" if not isinstance(n_trials, int) else f" ({n_trials} trials)")
    return [PolicySpec(label, "ilc", "sosmc_gym.policies.ilc")], []


def _single_thread_torch() -> None:
    """One torch thread: results independent of the thread count, no oversubscription in workers."""
    try:
        import torch
    except ImportError:  # pragma: no cover - only without torch, where loading fails anyway
        return
    torch.set_num_threads(1)


#: Loaded agents of this process: ("shipped", name) or (path, size, mtime) -> LoadedAgent.
#: SB3's deterministic ``predict`` does not change the network, so the weights are loaded once
#: per process and each episode gets a new :class:`~sosmc_gym.policies.agents.LoadedAgent` (its
#: own metadata copy, base_alpha and wrappers) around them.
_AGENT_CACHE: dict[tuple[Any, ...], Any] = {}


def _cached_agent(target: str | Path, env_id: str | None = None, plain: bool = False) -> Any:
    """The LoadedAgent of ``target`` (a shipped agent's bare name or a model path), loaded once per process.

    ``plain``: a Stable-Baselines3 or RL Zoo model without metadata, in the task of ``env_id`` (None: of its
    spaces), with the ``vecnormalize.pkl`` saved beside it (:func:`sosmc_gym.policies.agents.load_sb3_artefact`).
    """
    from ...policies import agents

    if not plain and agents.is_shipped_name(target):  # hash-checked against the manifest when it is loaded
        key: tuple[Any, ...] = ("shipped", str(target))
        source: str | Path = str(target)
    else:
        path = Path(target)
        try:
            st = path.stat()
        except OSError as exc:
            raise SosmcError(f"policy model file not found: {path} ({exc.strerror})") from exc
        key = (str(path.resolve()), st.st_size, st.st_mtime_ns, plain, env_id)
        source = path
    if key not in _AGENT_CACHE:
        _AGENT_CACHE[key] = agents.load_sb3_artefact(source, env_id) if plain else agents.load_agent(source)
    return _AGENT_CACHE[key]


def cached_agent(target: str | Path, env_id: str | None = None, plain: bool = False) -> Any:
    """The :class:`~sosmc_gym.policies.agents.LoadedAgent` of ``target`` (a shipped agent's bare name, checked
    against the manifest, or a model path), loaded once per process and shared (do not change it).

    ``plain`` (a spec of kind ``"sb3"``): a model file without metadata, in the task of ``env_id``."""
    return _cached_agent(target, env_id, plain)


def spec_agent(spec: PolicySpec) -> Any:
    """The shared :class:`~sosmc_gym.policies.agents.LoadedAgent` of an ``"agent"`` or ``"sb3"`` spec."""
    if spec.kind == "sb3":
        return _cached_agent(spec.target, dict(spec.kwargs).get("env_id"), plain=True)
    return _cached_agent(spec.target)


def single_thread_torch() -> None:
    """Run torch on one thread (results independent of the thread count, no oversubscription in workers)."""
    _single_thread_torch()


def _fresh_agent(
    target: str | Path, alpha: float | None, theta_hat0: tuple[float, float, float] | None = None,
    env_id: str | None = None, plain: bool = False,
) -> Any:
    """A new LoadedAgent for ``target``, sharing the (read-only) SB3 model.

    A residual agent's base controller starts from ``theta_hat0`` [kg, kg m, kg m^2] (set in the
    ``base_kwargs`` of this episode's copy of the metadata, which :meth:`LoadedAgent.wrap_env
    <sosmc_gym.policies.agents.LoadedAgent.wrap_env>` passes to the controller) and has base ``alpha``
    (None: the training value; ``theta_hat0`` overrides it).
    """
    import copy

    from ...policies import agents

    loaded = _cached_agent(target, env_id, plain=bool(plain))
    metadata = copy.deepcopy(loaded.metadata)
    residual = (metadata.get("wrappers") or {}).get("residual")
    if theta_hat0 is not None and isinstance(residual, dict):
        residual["base_kwargs"] = {**residual.get("base_kwargs", {}), "theta_hat0": tuple(theta_hat0)}
    norm = getattr(loaded, "obs_normalization", None)  # a plain SB3 / RL Zoo model's VecNormalize statistics
    extra = {} if norm is None else {"obs_normalization": norm}
    return agents.LoadedAgent(loaded.model, metadata, name=loaded.name, base_alpha=alpha, **extra)


def agent_label(path: Path, agent: Any | None = None) -> str:
    """Leaderboard label of a shipped or user agent: its name, else the file stem."""
    name = getattr(agent, "name", None) if agent is not None else None
    return f"RL {name}" if name else f"RL {path.stem}"


def shipped_agent_specs() -> tuple[list[PolicySpec], list[dict[str, str]]]:
    """Specs of every loadable shipped agent, and skip records (label, reason) for the others.

    Only agents of the manifest whose files match their SHA-256 are loaded (once here, so that a
    broken file is reported before the run); a listed file that does not match is refused and a
    model file the manifest does not list is ignored, each with a skip record, and neither is
    ever unpickled.
    """
    if not _module_available("sosmc_gym.policies.agents"):
        return [], [{"label": "RL agents", "reason": "sosmc_gym.policies.agents is not available in this installation"}]
    try:
        from ...policies import agents
    except Exception as exc:  # import errors of optional deps: skip, say why
        why = f"importing sosmc_gym.policies.agents failed: {exception_text(exc)}"
        return [], [{"label": "RL agents", "reason": why}]
    try:
        paths = list(agents.list_shipped_agents())
        refused = [{"label": f"RL {name}", "reason": why} for name, why in agents.shipped_agent_problems()]
    except Exception as exc:
        return [], [{"label": "RL agents", "reason": f"listing shipped agents failed: {exception_text(exc)}"}]
    if not paths:
        return [], [{"label": "RL agents", "reason": "no shipped agents found (sosmc_gym/policies/pretrained/*.zip "
                                                     "listed in MANIFEST.json)"}, *refused]
    if not _module_available("stable_baselines3"):
        return [], [
            {"label": f"RL {Path(p).stem}", "reason": "stable-baselines3 is not installed (pip install sosmc-gym[rl])"}
            for p in paths
        ] + refused
    specs: list[PolicySpec] = []
    skipped: list[dict[str, str]] = list(refused)
    _single_thread_torch()
    for p in paths:
        p = Path(p)
        try:
            agent = _cached_agent(p.stem)  # the bare name: only ever the shipped, hash-checked file
        except Exception as exc:
            skipped.append({"label": f"RL {p.stem}", "reason": f"loading {p.name} failed: {exception_text(exc)}"})
            continue
        specs.append(PolicySpec(agent_label(p, agent), "agent", p.stem))
    return specs, skipped


def default_policies(
    include_agents: bool = True, include_ilc: bool = True, include_ilc_relearn: bool = False,
    include_tuned: bool = True,
) -> tuple[list[PolicySpec], list[dict[str, str]]]:
    """The ranked set: reference controllers, the tuned ones, the shipped ILC, shipped agents; plus the skip
    records.

    ``include_ilc_relearn`` adds the ILC re-learned on every scenario (a yardstick, not one-shot);
    ``include_tuned`` the tuned reference controllers (:func:`tuned_specs`).
    """
    specs = reference_specs()
    skipped: list[dict[str, str]] = []
    if include_tuned:
        extra, why = tuned_specs()
        specs += extra
        skipped += why
    if include_ilc:
        extra, why = shipped_ilc_specs()
        specs += extra
        skipped += why
    if include_ilc_relearn:
        extra, why = ilc_specs()
        specs += extra
        skipped += why
    if include_agents:
        extra, why = shipped_agent_specs()
        specs += extra
        skipped += why
    return specs, skipped


# ---------------------------------------------------------------------------
# user policies


@contextlib.contextmanager
def _working_directory_importable() -> Iterator[None]:
    """The working directory first on ``sys.path`` for the block (as ``python -c`` has it), then as before."""
    cwd = os.getcwd()
    sys.path.insert(0, cwd)
    try:
        yield
    finally:
        with contextlib.suppress(ValueError):
            sys.path.remove(cwd)  # the first occurrence: the one inserted above


def resolve_callable(target: str) -> Any:
    """Import ``module:attr`` (``attr`` may be dotted) and return the object.

    The module is imported with the working directory first on the import path (as ``python -c "import
    module"`` run there would), so ``--policy mymodule:act`` finds ``./mymodule.py``; worker processes start in
    the same directory and import it the same way.
    """
    module_name, sep, attr = target.partition(":")
    if not sep or not module_name or not attr:
        raise SosmcError(f"a policy must be 'module:callable' or a .zip model file, got {target!r}")
    try:
        with _working_directory_importable():
            obj: Any = importlib.import_module(module_name)
    except (ImportError, SyntaxError) as exc:  # SyntaxError: the module's code does not compile
        raise SosmcError(f"cannot import module {module_name!r} of policy {target!r}: {exc}") from exc
    except (Exception, SystemExit, KeyboardInterrupt) as exc:  # the module's own code failed while importing
        from ..backends import must_propagate

        if must_propagate(exc):  # the run's Ctrl-C/SIGTERM or the build's timeout: not the module's error
            raise
        why = exception_text(exc)
        raise SosmcError(f"importing module {module_name!r} of policy {target!r} failed: {why}") from exc
    for part in attr.split("."):
        try:
            obj = getattr(obj, part)
        except AttributeError:
            raise SosmcError(f"module {module_name!r} has no attribute {attr!r} (policy {target!r})") from None
    if not callable(obj):
        raise SosmcError(f"policy {target!r} is not callable: {type(obj).__name__}")
    return obj


#: Parameters a factory is given (:func:`_instantiate`): a callable whose one required argument is one of
#: these is a factory, not a function of the observation.
FACTORY_PARAMETERS = ("theta_hat0", "alpha")


def _is_obs_function(obj: Any) -> bool:
    """True if ``obj`` is a function of one required positional argument (``obs -> action``), other than
    :data:`FACTORY_PARAMETERS` (``make_policy(theta_hat0)`` is a factory)."""
    if inspect.isclass(obj):
        return False
    try:
        sig = inspect.signature(obj)
    except (TypeError, ValueError):
        return False
    required = [
        p for p in sig.parameters.values()
        if p.default is inspect.Parameter.empty
        and p.kind in (inspect.Parameter.POSITIONAL_ONLY, inspect.Parameter.POSITIONAL_OR_KEYWORD)
    ]  # fmt: skip
    return len(required) == 1 and required[0].name not in FACTORY_PARAMETERS


def _accepts(obj: Any, name: str, var_keyword: bool) -> bool:
    """Whether ``obj`` takes the keyword ``name`` (or, if ``var_keyword``, any keyword: ``**kwargs``)."""
    try:
        params = inspect.signature(obj).parameters
    except (TypeError, ValueError):
        return False
    p = params.get(name)
    if p is not None:
        return p.kind in (inspect.Parameter.POSITIONAL_OR_KEYWORD, inspect.Parameter.KEYWORD_ONLY)
    return var_keyword and any(q.kind is inspect.Parameter.VAR_KEYWORD for q in params.values())


def _instantiate(obj: Any, alpha: float | None, theta_hat0: tuple[float, float, float] | None = None) -> Any:
    """A fresh policy from ``obj``: the function itself, or what the factory returns.

    A factory gets ``theta_hat0`` if it names that parameter, ``alpha`` if it names it or takes
    ``**kwargs``; one that takes ``alpha`` only cannot start from an estimate that is not a multiple
    of the nominal (``alpha`` None): :class:`SosmcError`.
    """
    if _is_obs_function(obj):
        return obj
    kw: dict[str, Any] = {}
    takes_estimate = theta_hat0 is not None and _accepts(obj, "theta_hat0", var_keyword=False)
    if takes_estimate:
        kw["theta_hat0"] = tuple(theta_hat0)  # type: ignore[arg-type]
    if _accepts(obj, "alpha", var_keyword=True):
        if alpha is not None:
            kw["alpha"] = alpha
        elif not takes_estimate:
            raise SosmcError(
                f"the policy factory {getattr(obj, '__name__', obj)!r} takes alpha but not theta_hat0, and this "
                f"scenario's initial estimate theta_hat0={list(theta_hat0 or ())} is not a multiple alpha * "
                "[15, 5, 25/3] of the nominal: add a theta_hat0 parameter to the factory"
            )
    policy = obj(**kw)
    if not (hasattr(policy, "predict") or callable(policy)):
        raise SosmcError(
            f"the policy factory {getattr(obj, '__name__', obj)!r} returned {type(policy).__name__}, "
            "which has neither predict(obs, ...) nor __call__(obs)"
        )
    return policy


def load_sb3_model(path: Path, env_id: str | None = None) -> Any:
    """Load a Stable-Baselines3 or RL Zoo model file (no metadata) as the agent of its task.

    See :func:`sosmc_gym.policies.agents.load_sb3_artefact`: the file is checked first (a whole zip with
    SB3's entries, nothing unpickled yet), each SB3 algorithm is tried in turn, the task (residual or
    direct, which base controller) comes from the model's spaces or ``env_id``, and a ``vecnormalize.pkl``
    saved with the model is applied to its observations.

    Raises
    ------
    SosmcError
        The file cannot be read, is not an SB3 model zip, no algorithm loads it, its spaces fit no task (or
        several: give ``env_id``) or not ``env_id``'s; the message names the file.
    ModuleNotFoundError
        Stable-Baselines3 is not installed.

    .. warning:: This unpickles the file: it can run arbitrary code. Load only files you trust. (Its
       ``vecnormalize.pkl`` is read as data only, by an allow-list unpickler that cannot run code.)
    """
    from ...policies.agents import load_sb3_artefact

    return load_sb3_artefact(Path(path), env_id)


def parse_user_policy(text: str, env_id: str | None = None, announce: Any = None) -> PolicySpec:
    """A spec for ``--policy TEXT``: an SB3 ``.zip`` file or ``module:callable``.

    The target is checked here, so a mistake fails before the run starts: the file exists and
    is loaded once (its metadata and model are valid: :func:`sosmc_gym.policies.agents.load_agent`
    or :func:`load_sb3_model`), the module imports, the attribute is callable. A model file is
    the user's choice: naming it trusts it (loading unpickles it).

    A model without sosmc-gym metadata (plain SB3, the RL Zoo) runs in the task of its spaces or of
    ``env_id`` (``--env``, a registered id), with the ``vecnormalize.pkl`` saved beside it applied to its
    observations; ``announce(text)`` is told which statistics file is applied. The spec (kind ``"sb3"``)
    records the id, so every worker rebuilds the same task. With metadata, ``env_id`` must fit the model.

    Raises
    ------
    SosmcError
        With a one-line message naming the file or module and what is wrong (also: an unknown
        ``env_id``, or a model whose spaces fit no task, several tasks, or not ``env_id``'s).
    ModuleNotFoundError
        A ``.zip`` policy needs Stable-Baselines3, which is not installed.
    """
    if text.endswith(".zip"):
        path = Path(text).expanduser()
        if not path.is_file():
            raise SosmcError(f"policy model file not found: {path}")
        from ...policies import agents

        if env_id is not None:
            agents.check_env_id(env_id)
        _single_thread_torch()
        if agents.metadata_path(path).exists():  # trained here: its wrappers come from the metadata
            agent = _cached_agent(path.resolve())  # validates metadata and model now, reused by -j 1
            if env_id is not None:
                agents.infer_task(agent.model, path, env_id)  # the id's spaces must be the model's
            return PolicySpec(agent_label(path), "agent", str(path.resolve()))
        # a plain SB3 / RL Zoo model: the task of its spaces (or --env), its VecNormalize statistics
        agent = agents.load_sb3_artefact(path.resolve(), env_id, announce=announce)
        used = agent.metadata["task"]
        key = (str(path.resolve()), path.stat().st_size, path.stat().st_mtime_ns, True, used)
        _AGENT_CACHE[key] = agent  # reused by -j 1
        return PolicySpec(f"SB3 {path.stem}", "sb3", str(path.resolve()), (("env_id", used),))
    resolve_callable(text)
    return PolicySpec(text, "callable", text)


__all__ = [
    "COST_RANK",
    "KINDS",
    "REFERENCE_LABEL",
    "REFERENCE_POLICIES",
    "SHIPPED_ILC",
    "TUNED_POLICIES",
    "PolicySpec",
    "cached_agent",
    "default_policies",
    "ilc_specs",
    "load_sb3_model",
    "parse_user_policy",
    "reference_exposure",
    "reference_kwargs",
    "reference_specs",
    "resolve_callable",
    "shipped_agent_specs",
    "shipped_ilc_specs",
    "single_thread_torch",
    "spec_agent",
    "submission_order",
    "tuned_specs",
]
