"""Loading contract of the trained RL agents (Stable-Baselines3 models with JSON metadata).

A shipped agent is a pair of files in ``sosmc_gym/policies/pretrained/``: ``<name>.zip`` (the SB3 model)
and ``<name>.json`` (its metadata: algorithm, task, wrappers, hyperparameters, seed, timesteps,
wall time, package versions, git commit, env configuration and the command that produced it).

>>> from sosmc_gym.policies.agents import list_shipped_agents, load_agent   # doctest: +SKIP
>>> agent = load_agent(list_shipped_agents()[0])                    # doctest: +SKIP
>>> sosmc_gym.evaluate(agent).rms_r                                 # doctest: +SKIP

:func:`sosmc_gym.evaluate` calls :meth:`LoadedAgent.wrap_env`, which adds the wrappers the agent
was trained with (the residual wrapper with its base controller, or the observation scaling of
a direct agent). For a scenario with another initial estimate ``alpha`` of the residual base
controller, pass ``load_agent(path, base_alpha=alpha)`` or set ``agent.base_alpha = alpha``
before evaluating; the policy network itself is unchanged.

Stable-Baselines3 and torch are imported lazily inside the functions that need them, so
``import sosmc_gym`` (and this module) work without them.

Which files are unpickled
-------------------------
Loading an SB3 model unpickles Python objects (it can run arbitrary code), so only two kinds of
file are ever loaded:

- **shipped** files: listed in ``sosmc_gym/policies/pretrained/MANIFEST.json`` with their SHA-256 and
  size, and whose bytes on disk match that entry (the bytes checked are the bytes loaded).
  :func:`list_shipped_agents` lists only those; a file in the folder that the manifest does
  not list is ignored, a listed file whose hash differs is refused (:func:`shipped_agent_problems`
  says why). ``load_agent("ppo_residual_sosmc_suite2_turning")``, a bare name (no path separator, no suffix), resolves
  only to the shipped agent of that name, never to a file of the working directory; so does
  any path into the shipped folder itself. The shipped ILC (``ilc_sosmc.npz``) is checked the
  same way (:func:`shipped_file`) and read with ``allow_pickle=False``.
- **user-named** files: a path (``./x.zip``, ``runs/a/final.zip``, anything with a separator
  or a suffix) is loaded as named: naming it is trusting it.

The ``vecnormalize.pkl`` saved beside a plain SB3 or RL Zoo model (:func:`vecnormalize_beside`) is neither:
nobody named it, so it is read as data only, by an allow-list unpickler that cannot run code
(:func:`read_vecnormalize`).

The manifest is regenerated (after training into ``sosmc_gym/policies/pretrained/``) by
``python -m sosmc_gym.commands.manifest --write-manifest``; ``--check-manifest`` compares it
with the files on disk (exit 1 on a difference).

A file that is not what it should be (bad or non-object JSON, missing metadata keys, not a zip,
a truncated zip, a zip that is not an SB3 model, a model whose spaces do not fit its task)
raises :class:`~sosmc_gym.errors.SosmcError` with a one-line message naming the file and the problem.

Modules (every public name is importable from this package): ``metadata`` (the ``<name>.json``), ``manifest``
(the shipped files and their SHA-256), ``files`` (SB3 model zips and the classes that load them), ``vecnormalize``
(the data-only reader of ``vecnormalize.pkl``), ``tasks`` (an agent's wrappers, a plain model's task) and
``load`` (:class:`LoadedAgent`, :func:`load_agent`, :func:`load_sb3_artefact`).
"""

from __future__ import annotations

from .files import (
    RECURRENT_POLICY_MODULE,
    SB3_ALGOS,
    SB3_CONTRIB_MISSING,
    SB3_ZIP_ENTRIES,
    check_sb3_zip,
    load_sb3_file,
    zip_is_recurrent,
)
from .load import (
    LoadedAgent,
    is_recurrent_model,
    load_agent,
    load_sb3_artefact,
)
from .manifest import (
    MANIFEST_NAME,
    MANIFEST_VERSION,
    PRETRAINED_DIR,
    SHIPPED_SUFFIXES,
    WRITE_MANIFEST_COMMAND,
    build_manifest,
    check_manifest,
    file_sha256,
    is_shipped_name,
    list_shipped_agents,
    manifest_path,
    read_manifest,
    read_shipped,
    shipped_agent_names,
    shipped_agent_problems,
    shipped_file,
    write_manifest,
)
from .metadata import (
    ALGOS,
    METADATA_VERSION,
    OBSERVATION_KINDS,
    REQUIRED_METADATA_KEYS,
    metadata_path,
    parse_metadata,
    read_metadata,
    residual_observation,
)
from .tasks import (
    check_env_id,
    env_task,
    infer_task,
    rtrobot_env_ids,
    task_variants,
    wrap_for_task,
)
from .vecnormalize import (
    VECNORMALIZE_NAME,
    ObsNormalization,
    read_vecnormalize,
    vecnormalize_beside,
)

__all__ = [
    "ALGOS",
    "MANIFEST_NAME",
    "MANIFEST_VERSION",
    "METADATA_VERSION",
    "OBSERVATION_KINDS",
    "PRETRAINED_DIR",
    "RECURRENT_POLICY_MODULE",
    "REQUIRED_METADATA_KEYS",
    "SB3_ALGOS",
    "SB3_CONTRIB_MISSING",
    "SB3_ZIP_ENTRIES",
    "SHIPPED_SUFFIXES",
    "VECNORMALIZE_NAME",
    "WRITE_MANIFEST_COMMAND",
    "LoadedAgent",
    "ObsNormalization",
    "build_manifest",
    "check_env_id",
    "check_manifest",
    "check_sb3_zip",
    "env_task",
    "file_sha256",
    "infer_task",
    "is_recurrent_model",
    "is_shipped_name",
    "list_shipped_agents",
    "load_agent",
    "load_sb3_artefact",
    "load_sb3_file",
    "manifest_path",
    "metadata_path",
    "parse_metadata",
    "read_manifest",
    "read_metadata",
    "read_shipped",
    "read_vecnormalize",
    "residual_observation",
    "rtrobot_env_ids",
    "shipped_agent_names",
    "shipped_agent_problems",
    "shipped_file",
    "task_variants",
    "vecnormalize_beside",
    "wrap_for_task",
    "write_manifest",
    "zip_is_recurrent",
]
