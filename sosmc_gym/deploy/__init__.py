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

__all__ = ["load"]


def load(path: Any, **kwargs: Any) -> Any:
    """The policy of an export folder: :func:`sosmc_gym.deploy.runtime.load` (see there)."""
    from .runtime import load as _load

    return _load(path, **kwargs)
