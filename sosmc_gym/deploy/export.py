"""Write an export folder: a trained agent's actor as ONNX, its base controller and observation contract.

``sosmc-gym export NAME|MODEL.zip|CONTROLLER --out DIR`` (:func:`export_policy`) writes, into a folder it
claims exclusively (:func:`sosmc_gym.files.claim_dir`; every file written atomically):

- ``policy.onnx``: the actor network of a trained agent, deterministic (the mean action, clipped to the
  action space as Stable-Baselines3's ``predict(deterministic=True)`` does; SAC/TD3: the tanh-squashed action,
  unscaled). A RecurrentPPO agent's LSTM state is an explicit input and output (``h``, ``c``, shape
  ``(layers, 1, hidden)``; zeros at an episode's start). Exported with torch's TorchScript-based exporter
  (``dynamo=False``: no onnxscript needed), opset :data:`OPSET`; ``onnx.checker`` passes.
- ``controller.json``: the base controller (or the exported reference controller): law, Table 1 gains,
  adaptation gain, initial estimate, ``Ts``, ``u_max`` (:class:`sosmc_gym.deploy.reference.ReferenceLaw`).
- ``policy.json``: what the policy is (kind ``residual``, ``direct`` or ``reference``), its source and
  provenance, the network's inputs and outputs, and the observation contract (names, units, divisors, order,
  clipping, the sign ``sigma``, the memory, VecNormalize statistics) and the action contract.
- ``reference.mat`` / ``reference.csv``: 400 samples of the (base) controller in closed loop on the nominal
  task: the measurement it read and the command and states it produced (a MATLAB or C port checks itself
  against them); ``episode.mat`` / ``episode.csv`` (a trained agent): 400 samples of the torch policy on the
  nominal task: measurement, observation, network output, command, env action.
- ``MANIFEST.json``: SHA-256 and size of every other file; :func:`sosmc_gym.deploy.load` checks them.

torch, Stable-Baselines3, onnx and scipy are imported inside the functions that need them.
"""

from __future__ import annotations

import csv
import hashlib
import io
import json
import sys
import warnings
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import SosmcError
from .reference import OBS_NAMES, OBS_UNITS, ReferenceLaw

#: Format of an export folder (``policy.json``'s ``format`` and ``format_version``).
FORMAT = "sosmc-gym-export"
FORMAT_VERSION = 1
#: The ONNX opset of ``policy.onnx``.
OPSET = 17
#: Samples of the reference vectors.
N_REFERENCE_STEPS = 400
#: File names of an export folder.
POLICY_JSON, CONTROLLER_JSON, ONNX_FILE, MANIFEST = "policy.json", "controller.json", "policy.onnx", "MANIFEST.json"
REFERENCE_MAT, REFERENCE_CSV, EPISODE_MAT, EPISODE_CSV = "reference.mat", "reference.csv", "episode.mat", "episode.csv"
#: Every file an export may write besides the manifest.
EXPORT_FILES = (POLICY_JSON, CONTROLLER_JSON, ONNX_FILE, REFERENCE_MAT, REFERENCE_CSV, EPISODE_MAT, EPISODE_CSV)

#: What installing the writer's dependencies takes (quoted in messages).
DEPLOY_EXTRA = "pip install 'sosmc-gym[rl,deploy]'"


# ---------------------------------------------------------------------------
# the base controller


def controller_document(ctrl: Any) -> dict[str, Any]:
    """``controller.json`` of a package controller (AdaptiveSOSMC, Kelly, ComputedTorquePD): law, gains, estimate.

    The adaptation gain and initial estimate are the expressions of :meth:`GainParams.as_array`.
    """
    from ..controllers import AdaptiveSOSMC, ComputedTorquePD, Kelly
    from ..sim.params import THETA_HAT_NOMINAL

    if isinstance(ctrl, AdaptiveSOSMC):
        law = "sosmc_modified" if ctrl.modified else "sosmc"
    elif isinstance(ctrl, Kelly):
        law = "kelly"
    elif isinstance(ctrl, ComputedTorquePD):
        law = "pd"
    else:
        raise SosmcError(f"a {type(ctrl).__name__} base controller has no numpy port (exportable: SOSMC, modified "
                         "SOSMC, Kelly, PD)")  # fmt: skip
    g = ctrl.gains
    th0 = ctrl.theta_hat0
    theta_hat0 = (ctrl.alpha * np.asarray(THETA_HAT_NOMINAL)) if th0 is None else np.asarray(th0, dtype=np.float64)
    doc = {"law": law, "K_p": list(g.K_p), "K_d": list(g.K_d), "Omega": list(g.Omega), "Lambda": list(g.Lambda),
           "K_s": list(g.K_s), "Phi": list(g.Phi), "Gamma": (ctrl.gamma * np.asarray(g.Gamma_shape)).tolist(),
           "tau_clip": float(g.tau_clip), "theta_hat0": [float(v) for v in theta_hat0], "Ts": float(ctrl.Ts),
           "u_max": [float(v) for v in ctrl.u_max]}  # fmt: skip
    ReferenceLaw.from_dict(doc)  # the runtime can build it
    doc["units"] = {"K_p": "1/s^2", "K_d": "1/s", "Omega": "1/s^2", "Lambda": "1/s", "K_s": "m/s^2, rad/s^2",
                    "Phi": "m/s, rad/s", "Gamma": "SI", "tau_clip": "s", "theta_hat0": "kg, kg m, kg m^2",
                    "Ts": "s", "u_max": "N, N m"}  # fmt: skip
    doc["gamma"] = float(ctrl.gamma)
    doc["alpha"] = float(ctrl.alpha)
    doc["gains_table"] = "SPEC section 4 / the paper's Table 1; Gamma = gamma * Gamma_shape"
    return doc


def reference_vectors(ctrl: Any, n_steps: int = N_REFERENCE_STEPS) -> dict[str, np.ndarray]:
    """``n_steps`` samples of ``ctrl`` alone in closed loop on the nominal task (its own kernel, numba).

    Returns ``obs`` (n, 14): the measurement read at each sample; ``u`` (n, 2): the command [N, N m];
    ``s`` and ``s_dot`` (n, 2) (SOSMC: ``s`` after the sample and ``s_dot`` at it; Kelly: ``w`` and ``v``;
    PD: zeros); ``theta_hat`` (n, 3): the estimate after the sample.
    """
    from ..controllers import AdaptiveSOSMC, Kelly
    from ..envs.env import RTRobotEnv

    env = RTRobotEnv()
    ctrl.bind_env(env)
    ctrl.reset()
    obs, _ = env.reset(seed=0)
    rows: dict[str, list[np.ndarray]] = {"obs": [], "u": [], "s": [], "s_dot": [], "theta_hat": []}
    for _ in range(n_steps):
        o = np.asarray(obs, dtype=np.float64)
        u = ctrl.compute(o)
        if isinstance(ctrl, AdaptiveSOSMC):
            s, sd = ctrl.s, ctrl.s_dot
        elif isinstance(ctrl, Kelly):
            s, sd = ctrl.w, ctrl.v
        else:
            s, sd = np.zeros(2), np.zeros(2)
        for key, v in (("obs", o), ("u", u), ("s", s), ("s_dot", sd), ("theta_hat", ctrl.theta_hat)):
            rows[key].append(np.array(v, dtype=np.float64))
        obs, _, terminated, truncated, _ = env.step(np.clip(u / np.asarray(ctrl.u_max), -1.0, 1.0).astype(np.float32))
        if terminated or truncated:
            break
    env.close()
    return {k: np.stack(v) for k, v in rows.items()}


def _columns(vectors: dict[str, np.ndarray], names: dict[str, list[str]]) -> tuple[list[str], np.ndarray]:
    head, cols = [], []
    for key, arr in vectors.items():
        a = np.asarray(arr, dtype=np.float64).reshape(len(arr), -1)
        head += names.get(key) or [f"{key}_{j}" for j in range(a.shape[1])]
        cols.append(a)
    return head, np.concatenate(cols, axis=1)


def csv_bytes(vectors: dict[str, np.ndarray], names: dict[str, list[str]]) -> bytes:
    """One CSV of ``vectors`` (a header row of names, then one row per sample, ``repr`` precision)."""
    head, table = _columns(vectors, names)
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(head)
    for row in table:
        w.writerow([repr(float(v)) for v in row])
    return buf.getvalue().encode("utf-8")


def mat_bytes(vectors: dict[str, np.ndarray], names: dict[str, list[str]]) -> bytes:
    """A MATLAB v5 ``.mat`` of ``vectors`` (one double matrix per key, and ``<key>_names`` cell arrays)."""
    from scipy.io import savemat

    doc: dict[str, Any] = {k: np.asarray(v, dtype=np.float64) for k, v in vectors.items()}
    for k, n in names.items():
        doc[f"{k}_names"] = np.array(n, dtype=object)
    buf = io.BytesIO()
    savemat(buf, doc, do_compression=False, oned_as="column")
    return buf.getvalue()


def reference_names() -> dict[str, list[str]]:
    """The column names of the reference vectors."""
    return {"obs": list(OBS_NAMES), "u": ["u_F", "u_T"], "s": ["s_r", "s_phi"], "s_dot": ["s_dot_r", "s_dot_phi"],
            "theta_hat": ["theta_hat1", "theta_hat2", "theta_hat3"]}  # fmt: skip


# ---------------------------------------------------------------------------
# the observation contract


def observation_contract(wrappers: dict[str, Any], obs_normalization: Any, n_obs: int) -> dict[str, Any]:
    """The observation a trained agent's network reads, as data: how to build it from the measurement.

    Mirrors :class:`~sosmc_gym.envs.wrappers.ResidualAction` (residual agents) and
    :class:`~sosmc_gym.envs.wrappers.ScaledObservation` or the raw RTRobot observation (direct agents).
    """
    from ..envs import wrappers as w
    from ..envs.env import RTRobotEnv
    from ..policies.agents import residual_observation

    env = RTRobotEnv()
    clock = {"period_s": float(env.trajectory.period), "horizon_s": float(env.n_steps * env.Ts),
             "Ts": float(env.Ts)}  # fmt: skip
    env.close()
    res = wrappers.get("residual")
    kind = residual_observation(wrappers) if res is not None else str(wrappers.get("observation", "scaled"))
    units = [*OBS_UNITS, "N", "N m", "m", "rad", "m/s", "rad/s", "1", "1", "1", "1", "1", "1"]
    full_scale = [*w.OBS_SCALE.tolist(), *w.U_SCALE.tolist(), *w.s_scale("full").tolist(),
                  *w.S_DOT_SCALE.tolist(), w.THETA_SCALE, w.THETA_SCALE, w.THETA_SCALE, 1.0, 1.0, 1.0]  # fmt: skip
    sources = [*OBS_NAMES, "u_base_F", "u_base_T", "s_r", "s_phi", "s_dot_r", "s_dot_phi",
               "theta_hat1/theta_nominal1 - 1", "theta_hat2/theta_nominal2 - 1", "theta_hat3/theta_nominal3 - 1",
               "sin(2 pi t / period)", "cos(2 pi t / period)", "t / horizon"]  # fmt: skip
    doc: dict[str, Any] = {"kind": kind, "dtype": "float32", "clip": float(w.OBS_CLIP),
                           "measurement": {"names": list(OBS_NAMES), "units": list(OBS_UNITS)},
                           "clock": clock, "theta_nominal": [15.0, 5.0, 25.0 / 3.0]}  # fmt: skip
    if res is not None:
        s_sc = w.s_scale(kind).tolist()
        full_scale[16:18] = s_sc
        names = list(w.residual_obs_names(kind))
        index = list(range(w.N_RESIDUAL_OBS)) if kind == "full" else list(w.INVARIANT_OBS_INDEX)
        sigma_rule = {"full": "none", "invariant": "path_sense", "turning": "turning_sense",
                      "turning_wide": "turning_sense"}[kind]  # fmt: skip
        signed = [n.startswith("sigma_") for n in names]
        history = int(wrappers.get("history", 0))
        hist_index = w.history_index(names).tolist() if history else []
        doc.update({"full_scale": full_scale, "index": index, "signed": signed, "sigma": sigma_rule,
                    "history": history, "history_index": hist_index,
                    "history_entries": w.N_HISTORY_ENTRIES})  # fmt: skip
        all_names = names + list(w.history_names(names, history))
    elif kind == "scaled":
        names = list(w.SCALED_OBS_NAMES)
        index = [*range(len(OBS_NAMES)), 23, 24, 25]
        doc.update({"full_scale": full_scale, "index": index, "signed": [False] * len(index), "sigma": "none",
                    "history": 0, "history_index": [], "history_entries": w.N_HISTORY_ENTRIES})  # fmt: skip
        all_names = names
    else:  # raw: the measurement as is
        all_names = list(OBS_NAMES)
        index = list(range(len(OBS_NAMES)))
        doc.update({"full_scale": [1.0] * len(OBS_NAMES) + full_scale[14:], "index": index,
                    "signed": [False] * len(index), "sigma": "none", "history": 0, "history_index": [],
                    "history_entries": w.N_HISTORY_ENTRIES, "clip": None})  # fmt: skip
    if len(all_names) != n_obs:
        raise SosmcError(f"the model reads {n_obs} observations, its task's contract has {len(all_names)}")
    doc["names"] = all_names
    divisors = full_scale if kind != "raw" else [1.0] * len(full_scale)
    features = [{"name": all_names[i], "source": sources[j], "unit": units[j], "divisor": divisors[j]}
                for i, j in enumerate(index)]  # fmt: skip
    n_base = len(features)
    for j in range(int(doc.get("history", 0))):  # the memory: the sample j + 1 back, newest first
        for q, h in enumerate([*doc["history_index"], None, None]):
            name = all_names[n_base + j * len(doc["history_index"]) + j * 2 + q]
            what = features[h]["name"] if h is not None else ("a_F", "a_T")[q - len(doc["history_index"])]
            features.append({"name": name, "source": f"{what}, {j + 1} sample(s) back (0 before the episode had it)",
                             "unit": "1", "divisor": 1.0})  # fmt: skip
    doc["features"] = features
    doc["normalization"] = None if obs_normalization is None else {
        "mean": list(obs_normalization.mean), "var": list(obs_normalization.var),
        "epsilon": float(obs_normalization.epsilon), "clip": float(obs_normalization.clip_obs),
        "rule": "clip((o - mean) / sqrt(var + epsilon), -clip, clip), after the features, as float32"}  # fmt: skip
    return doc


# ---------------------------------------------------------------------------
# the actor network


def actor_module(model: Any) -> tuple[Any, dict[str, Any]]:
    """A torch module of ``model``'s deterministic actor, and its description (inputs, outputs, recurrence).

    Non-recurrent: ``forward(obs) -> action``, obs float32 ``(batch, n_obs)``. RecurrentPPO:
    ``forward(obs, h, c) -> (action, h_out, c_out)``, batch 1.

    Raises
    ------
    SosmcError
        A policy this exporter does not know (one line naming it).
    """
    import torch
    from stable_baselines3.common.distributions import DiagGaussianDistribution, StateDependentNoiseDistribution
    from stable_baselines3.common.preprocessing import preprocess_obs

    policy = model.policy
    space = model.action_space
    low = torch.as_tensor(np.asarray(space.low, dtype=np.float32))
    high = torch.as_tensor(np.asarray(space.high, dtype=np.float32))
    obs_space = model.observation_space
    name = type(policy).__name__

    def features(obs: Any, extractor: Any) -> Any:
        return extractor(preprocess_obs(obs, obs_space, normalize_images=policy.normalize_images))

    def unscale(a: Any) -> Any:  # BasePolicy.unscale_action
        return low + (0.5 * (a + 1.0) * (high - low))

    if hasattr(policy, "lstm_actor"):  # sb3-contrib RecurrentActorCriticPolicy
        if not isinstance(policy.action_dist, DiagGaussianDistribution) or policy.squash_output:
            raise SosmcError(f"cannot export a {name} with a {type(policy.action_dist).__name__} action distribution")
        lstm = policy.lstm_actor

        class RecurrentActor(torch.nn.Module):
            def __init__(self) -> None:
                super().__init__()
                self.policy = policy

            def forward(self, obs: Any, h: Any, c: Any) -> Any:
                f = features(obs, policy.pi_features_extractor)
                out, (h2, c2) = lstm(f.reshape(1, 1, lstm.input_size), (h, c))
                latent = policy.mlp_extractor.forward_actor(out.reshape(1, -1))
                return torch.clamp(policy.action_net(latent), low, high), h2, c2

        desc = {"recurrent": True, "hidden_size": int(lstm.hidden_size), "num_layers": int(lstm.num_layers),
                "inputs": ["obs", "h", "c"], "outputs": ["action", "h_out", "c_out"]}  # fmt: skip
        return RecurrentActor().eval(), desc
    desc = {"recurrent": False, "inputs": ["obs"], "outputs": ["action"]}
    if hasattr(policy, "mlp_extractor") and hasattr(policy, "action_net"):  # PPO/A2C ActorCriticPolicy
        dist = policy.action_dist
        if not isinstance(dist, (DiagGaussianDistribution, StateDependentNoiseDistribution)) or policy.squash_output:
            raise SosmcError(f"cannot export a {name} with a {type(dist).__name__} action distribution"
                             + (" and squashed output" if policy.squash_output else ""))  # fmt: skip

        class Actor(torch.nn.Module):
            def __init__(self) -> None:
                super().__init__()
                self.policy = policy

            def forward(self, obs: Any) -> Any:
                latent = policy.mlp_extractor.forward_actor(features(obs, policy.pi_features_extractor))
                return torch.clamp(policy.action_net(latent), low, high)

        return Actor().eval(), desc
    actor = getattr(policy, "actor", None)
    if actor is not None and hasattr(actor, "latent_pi"):  # SAC: tanh of the mean
        class SacActor(torch.nn.Module):
            def __init__(self) -> None:
                super().__init__()
                self.actor = actor

            def forward(self, obs: Any) -> Any:
                return unscale(actor(obs, deterministic=True))

        return SacActor().eval(), desc
    if actor is not None and hasattr(actor, "mu"):  # TD3: tanh output
        class Td3Actor(torch.nn.Module):
            def __init__(self) -> None:
                super().__init__()
                self.actor = actor

            def forward(self, obs: Any) -> Any:
                return unscale(actor(obs))

        return Td3Actor().eval(), desc
    raise SosmcError(f"cannot export a {name}: the exporter knows SB3's PPO, SAC, TD3 and sb3-contrib's RecurrentPPO")


def onnx_bytes(module: Any, desc: dict[str, Any], n_obs: int) -> bytes:
    """``module`` as ONNX (opset :data:`OPSET`), checked by ``onnx.checker``."""
    import onnx
    import torch

    obs = torch.zeros(1, n_obs, dtype=torch.float32)
    if desc["recurrent"]:
        shape = (desc["num_layers"], 1, desc["hidden_size"])
        args: tuple[Any, ...] = (obs, torch.zeros(shape), torch.zeros(shape))
        dynamic = None
    else:
        args = (obs,)
        dynamic = {"obs": {0: "batch"}, "action": {0: "batch"}}
    buf = io.BytesIO()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # the legacy exporter's deprecation notice, the LSTM batch notice
        torch.onnx.export(module, args, buf, dynamo=False, opset_version=OPSET, input_names=desc["inputs"],
                          output_names=desc["outputs"], dynamic_axes=dynamic)  # fmt: skip
    data = buf.getvalue()
    proto = onnx.load_from_string(data)
    onnx.checker.check_model(proto, full_check=True)
    return data


# ---------------------------------------------------------------------------
# the writer


def _agent_episode(agent: Any, n_steps: int = N_REFERENCE_STEPS) -> dict[str, np.ndarray]:
    """``n_steps`` samples of the torch agent on the nominal task: measurement, observation, network output,
    command and env action."""
    import gymnasium as gym

    from ..envs.env import RTRobotEnv

    class Recorder(gym.Wrapper):
        def reset(self, **kw: Any) -> Any:
            obs, info = self.env.reset(**kw)
            self.last_obs = np.asarray(obs, dtype=np.float64)
            return obs, info

        def step(self, action: Any) -> Any:
            self.last_action = np.asarray(action, dtype=np.float64)
            out = self.env.step(action)
            self.last_obs = np.asarray(out[0], dtype=np.float64)
            return out

    raw = RTRobotEnv()
    rec = Recorder(raw)
    env = agent.wrap_env(rec)
    obs, _ = env.reset(seed=0)
    start = True
    rows: dict[str, list[np.ndarray]] = {"measurement": [], "obs": [], "a": [], "u": [], "action": []}
    for _ in range(n_steps):
        meas = rec.last_obs.copy()
        a, _ = agent.predict(np.asarray(obs)[None, :], episode_start=np.array([start]), deterministic=True)
        start = False
        a = np.asarray(a, dtype=np.float64).reshape(-1)
        rows["measurement"].append(meas)
        seen = obs if agent.obs_normalization is None else agent.obs_normalization(obs)  # what the network reads
        rows["obs"].append(np.asarray(seen, dtype=np.float64))
        rows["a"].append(a)
        obs, _, terminated, truncated, _ = env.step(a)
        rows["action"].append(rec.last_action.copy())
        rows["u"].append(rec.last_action * np.asarray(raw.u_max, dtype=np.float64))
        if terminated or truncated:
            break
    env.close()
    return {k: np.stack(v) for k, v in rows.items()}


def _sha256(data: bytes) -> str:
    return hashlib.sha256(data).hexdigest()


def _json(doc: Any) -> bytes:
    return (json.dumps(doc, indent=2, allow_nan=False) + "\n").encode("utf-8")


def resolve_source(source: str, env_id: str | None = None) -> tuple[str, Any]:
    """``("reference", controller)`` for a reference controller's name (``sosmc``, ``sosmc_modified``, ``kelly``,
    ``pd``, at their defaults: gamma = 100, alpha = 1), else ``("agent", LoadedAgent)``: a shipped agent's name
    (checked against the shipped manifest), or a model file with its ``.json`` metadata beside it
    (:func:`~sosmc_gym.policies.agents.load_agent`) or without (a plain SB3 or RL Zoo file, its task from its
    spaces and its ``vecnormalize.pkl`` read as data: :func:`~sosmc_gym.policies.agents.load_sb3_artefact`).

    .. warning:: A model file is unpickled: it can run arbitrary code. Name only files you trust."""
    from ..envs.wrappers import BASE_CONTROLLERS, make_base_controller
    from ..policies import agents

    if env_id is not None and (source in BASE_CONTROLLERS or agents.is_shipped_name(source)):
        raise SosmcError(f"--env names the task of a model file without metadata, not of {source!r}")
    if source in BASE_CONTROLLERS:
        return "reference", make_base_controller(source, alpha=1.0)
    if agents.is_shipped_name(source):
        if source not in agents.shipped_agent_names():
            raise SosmcError(f"unknown policy {source!r}: neither a reference controller {sorted(BASE_CONTROLLERS)} "
                             f"nor a shipped agent {agents.shipped_agent_names()} (a model file is a path ending in "
                             ".zip)")  # fmt: skip
        return "agent", agents.load_agent(source)
    path = Path(source).expanduser()
    if not path.is_file():
        raise SosmcError(f"policy model file not found: {source}")
    if agents.metadata_path(path).exists():
        agent = agents.load_agent(path)
        if env_id is not None:
            agents.infer_task(agent.model, path, env_id)
        return "agent", agent
    return "agent", agents.load_sb3_artefact(path, env_id, announce=lambda m: print(m, file=sys.stderr))


def export_policy(source: str, out: str | Path, force: bool = False, env_id: str | None = None) -> Path:
    """Write the export folder of ``source`` (see the module docstring) into ``out``; returns its path.

    Parameters
    ----------
    source : str
        A shipped agent's name, a model file (``.zip``, with its ``.json`` metadata or a plain SB3 file), or a
        reference controller's name (:func:`resolve_source`).
    out : str or Path
        The folder; claimed exclusively (an existing non-empty folder needs ``force``).
    force : bool
        Overwrite the files of a folder that holds a previous result.
    env_id : str, optional
        The registered id a model file without metadata was trained on, when its spaces fit several tasks.

    Raises
    ------
    SosmcError
        An unknown name, a file that is not a model, a policy the exporter does not know, a folder that
        exists (without ``force``) or that another run is writing: one line.
    """
    from ..files import check_dir_path, claim_dir, holds_anything, is_incomplete

    out_path = check_dir_path(out, "export folder")
    if out_path.is_dir() and holds_anything(out_path) and not is_incomplete(out_path) and not force:
        raise SosmcError(f"the export folder {str(out_path)!r} exists and is not empty; choose another or pass "
                         "--force to overwrite it")  # fmt: skip
    kind, obj = resolve_source(source, env_id)
    files: dict[str, bytes] = {}
    policy: dict[str, Any] = {"format": FORMAT, "format_version": FORMAT_VERSION}
    try:
        from .. import __version__ as version
    except ImportError:  # pragma: no cover
        version = "unknown"
    if kind == "reference":
        ctrl = obj
        policy.update({"kind": "reference", "name": source, "source": {"controller": source, "sosmc_gym": version},
                       "observation": {"kind": "measurement", "measurement": {"names": list(OBS_NAMES),
                                                                              "units": list(OBS_UNITS)}}})  # fmt: skip
    else:
        agent = obj
        model = agent.model
        n_obs = int(np.prod(model.observation_space.shape))
        module, desc = actor_module(model)
        files[ONNX_FILE] = onnx_bytes(module, desc, n_obs)
        wrappers = agent.wrappers
        contract = observation_contract(wrappers, agent.obs_normalization, n_obs)
        res = wrappers.get("residual")
        meta = agent.metadata
        policy.update({
            "kind": "residual" if res is not None else "direct",
            "name": agent.name,
            "source": {"algo": meta.get("algo"), "task": meta.get("task"), "seed": meta.get("seed"),
                       "timesteps": meta.get("timesteps"), "git_commit": meta.get("git_commit"),
                       "wrappers": wrappers, "sosmc_gym": version, "model": str(source)},
            "onnx": {"file": ONNX_FILE, "opset": OPSET, "exporter": "torch.onnx.export(dynamo=False)",
                     "torch": _torch_version(), **desc, "n_obs": n_obs, "dtype": "float32",
                     "deterministic": "the mean action clipped to the action space (SB3 predict(deterministic=True))"},
            "observation": contract,
        })  # fmt: skip
        if res is not None:
            ctrl = _base_of(agent)
            policy["action"] = {
                "rule": "u = u_base + scale * clip(a, -1, 1), u[1] *= sigma (invariant kinds); "
                        "action = float32(clip(u / u_max, -1, 1)); the plant applies action * u_max",
                "scale": [float(v) for v in res["scale"]], "signed_by_sigma": contract["sigma"] != "none"}  # fmt: skip
        else:
            ctrl = None
            policy["action"] = {"rule": "action = float32(a) (clipped to [-1, 1]); the plant applies action * u_max",
                                "u_max": _nominal_u_max()}  # fmt: skip
        ep = _agent_episode(agent)
        ep_names = {"measurement": list(OBS_NAMES), "obs": list(contract["names"]), "a": ["a_F", "a_T"],
                    "u": ["u_F", "u_T"], "action": ["action_F", "action_T"]}  # fmt: skip
        files[EPISODE_MAT] = mat_bytes(ep, ep_names)
        files[EPISODE_CSV] = csv_bytes(ep, ep_names)
        policy["episode"] = {"files": [EPISODE_MAT, EPISODE_CSV], "task": "nominal", "seed": 0,
                             "samples": len(ep["a"]), "columns": ep_names,
                             "what": "the torch policy on the nominal task: the measurement read at each sample, "
                                     "the observation the network reads (normalized, if the agent has VecNormalize "
                                     "statistics), the network output a, the command u and the env action"}  # fmt: skip
    if kind == "reference" or policy["kind"] == "residual":
        doc = controller_document(ctrl)
        files[CONTROLLER_JSON] = _json(doc)
        vec = reference_vectors(_fresh_copy(ctrl))
        names = reference_names()
        files[REFERENCE_MAT] = mat_bytes(vec, names)
        files[REFERENCE_CSV] = csv_bytes(vec, names)
        policy["controller"] = {"file": CONTROLLER_JSON, "law": doc["law"],
                                "reference": {"files": [REFERENCE_MAT, REFERENCE_CSV], "task": "nominal",
                                              "samples": len(vec["u"]), "columns": names,
                                              "what": "the controller alone in closed loop: the measurement read, "
                                                      "the command u, s (Kelly: w) after and s_dot (Kelly: v) at "
                                                      "the sample, theta_hat after it"}}  # fmt: skip
    files[POLICY_JSON] = _json(policy)
    manifest = {"format": FORMAT, "format_version": FORMAT_VERSION, "hash": "sha256",
                "files": {n: {"sha256": _sha256(b), "size": len(b)} for n, b in sorted(files.items())}}  # fmt: skip
    with claim_dir(out_path, force=force) as claim:
        for name in set(EXPORT_FILES) - set(files):  # a previous export's files this one does not write (--force)
            (out_path / name).unlink(missing_ok=True)
        for name, data in files.items():
            claim.write(name, data)
        claim.write(MANIFEST, _json(manifest))
    return out_path


def _torch_version() -> str:
    import torch

    return str(torch.__version__)


def _nominal_u_max() -> list[float]:
    from ..sim.params import DEFAULT_U_MAX

    return [float(v) for v in DEFAULT_U_MAX]


def _base_of(agent: Any) -> Any:
    """The base controller of a residual agent, as its wrapper builds it (its ``base_alpha``)."""
    from ..envs.env import RTRobotEnv

    env = agent.wrap_env(RTRobotEnv())
    e: Any = env
    while not hasattr(e, "base_controller"):
        e = e.env
    ctrl = e.base_controller
    env.close()
    return ctrl


def _fresh_copy(ctrl: Any) -> Any:
    """A copy of ``ctrl`` with the same law, gains, estimate, Ts and u_max (not its episode state)."""
    from ..controllers import AdaptiveSOSMC, ComputedTorquePD, Kelly

    common = {"gains": ctrl.gains, "Ts": ctrl.Ts, "u_max": ctrl.u_max, "alpha": ctrl.alpha,
              "theta_hat0": ctrl.theta_hat0}  # fmt: skip
    if isinstance(ctrl, AdaptiveSOSMC):
        return AdaptiveSOSMC(gamma=ctrl.gamma, modified=ctrl.modified, **common)
    if isinstance(ctrl, Kelly):
        return Kelly(gamma=ctrl.gamma, **common)
    if isinstance(ctrl, ComputedTorquePD):
        return ComputedTorquePD(**common)
    raise SosmcError(f"a {type(ctrl).__name__} has no numpy port")
