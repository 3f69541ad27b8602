"""Reference controllers (SPEC section 4) and their registry.

>>> from sosmc_gym.controllers import make_controller
>>> make_controller("sosmc", gamma=10).gamma
10.0
"""

from __future__ import annotations

from collections.abc import Callable
from functools import partial
from typing import Any

from ..errors import SosmcError
from .base import DEFAULT_U_MAX, AdaptiveSOSMC, ComputedTorquePD, Kelly, ReferenceController
from .regressors import Y_k, Y_s, sat

#: Named reference controllers. Names with a gamma suffix fix the adaptation gain.
CONTROLLERS: dict[str, Callable[..., ReferenceController]] = {
    "sosmc": AdaptiveSOSMC,
    "sosmc_g0": partial(AdaptiveSOSMC, gamma=0.0),
    "sosmc_g1": partial(AdaptiveSOSMC, gamma=1.0),
    "sosmc_g10": partial(AdaptiveSOSMC, gamma=10.0),
    "sosmc_g100": partial(AdaptiveSOSMC, gamma=100.0),
    "sosmc_modified": partial(AdaptiveSOSMC, modified=True),
    "kelly": Kelly,
    "pd": ComputedTorquePD,
}


def make_controller(name: str, **kwargs: Any) -> ReferenceController:
    """Build a reference controller by name.

    Parameters
    ----------
    name : str
        One of :data:`CONTROLLERS`.
    **kwargs
        Constructor arguments (``gamma``, ``alpha``, ``gains``, ``Ts``, ``u_max``, ...).
        Unknown keywords raise ``TypeError``.
    """
    if name not in CONTROLLERS:
        raise SosmcError(f"Unknown controller {name!r}. Available: {sorted(CONTROLLERS)}")
    return CONTROLLERS[name](**kwargs)


__all__ = [
    "CONTROLLERS",
    "DEFAULT_U_MAX",
    "AdaptiveSOSMC",
    "ComputedTorquePD",
    "Kelly",
    "ReferenceController",
    "Y_k",
    "Y_s",
    "make_controller",
    "sat",
]
