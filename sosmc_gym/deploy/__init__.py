"""Deployment: exported policies, the plant server and the real-time experiment runner (issue 34).

- :func:`load` (:mod:`sosmc_gym.deploy.runtime`) reads a folder written by ``sosmc-gym export``
  (:func:`sosmc_gym.deploy.export.export_policy`) and returns a :class:`~sosmc_gym.deploy.runtime.DeployedPolicy`
  with ``act(obs)`` and ``reset()``: it runs with numpy and onnxruntime only (no torch, no
  Stable-Baselines3, no numba), the base controller's law in plain numpy
  (:mod:`sosmc_gym.deploy.reference`).
- The writer (:mod:`sosmc_gym.deploy.export`) imports torch and Stable-Baselines3 lazily, inside its functions.

This module imports neither torch nor onnxruntime.
"""

from __future__ import annotations

from typing import Any

__all__ = ["load", "reference_policy"]


def load(path: Any, **kwargs: Any) -> Any:
    """The policy of an export folder: :func:`sosmc_gym.deploy.runtime.load` (see there)."""
    from .runtime import load as _load

    return _load(path, **kwargs)


def reference_policy(name: str, **kwargs: Any) -> Any:
    """A reference controller (``"sosmc"``, ``"sosmc_modified"``, ``"kelly"``, ``"pd"``; ``kwargs`` such as ``gamma``,
    ``alpha`` or ``theta_hat0`` as :func:`sosmc_gym.envs.wrappers.make_base_controller` takes them) as the runtime's
    :class:`~sosmc_gym.deploy.runtime.DeployedPolicy`, without an export folder: the same ``act``/``reset`` and the
    numpy law an exported ``controller.json`` gives."""
    from ..envs.wrappers import make_base_controller
    from .export import controller_document
    from .runtime import reference_policy as _reference_policy

    return _reference_policy(controller_document(make_base_controller(name, **kwargs)), name=name)
