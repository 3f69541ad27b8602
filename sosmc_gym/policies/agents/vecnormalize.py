"""SB3's saved ``VecNormalize`` statistics, read as data only by an allow-list unpickler that cannot run code."""

from __future__ import annotations

import collections
import pickle
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ...errors import SosmcError
from .files import one_line

#: File name of SB3's saved ``VecNormalize`` statistics (as the RL Zoo and SB3's docs name it).
VECNORMALIZE_NAME = "vecnormalize.pkl"


@dataclass(frozen=True)
class ObsNormalization:
    r"""Observation statistics of SB3's ``VecNormalize``, applied as it applies them at test time.

    .. math:: o' = \mathrm{clip}\left((o - \mu) / \sqrt{\sigma^2 + \epsilon}, -c, c\right)

    Parameters
    ----------
    mean, var : tuple of float
        Running mean and variance of each observation feature (the observation's units).
    epsilon : float
        Added to the variance [units squared].
    clip_obs : float
        Bound of the normalized observation [1].
    source : str
        The file the statistics came from (for messages and the leaderboard's provenance).
    """

    mean: tuple[float, ...]
    var: tuple[float, ...]
    epsilon: float = 1e-8
    clip_obs: float = 10.0
    source: str = ""

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        """The normalized observation(s), float32, same shape as ``obs`` (one row or a batch)."""
        o = np.asarray(obs, dtype=np.float64)
        mean, var = np.asarray(self.mean), np.asarray(self.var)
        return np.clip((o - mean) / np.sqrt(var + self.epsilon), -self.clip_obs, self.clip_obs).astype(np.float32)


def vecnormalize_beside(model_path: str | Path) -> Path | None:
    """The ``vecnormalize.pkl`` saved with a model, or None: only two places are looked at.

    The RL Zoo saves ``<log>/<algo>/<env>_N/<env>.zip`` and ``<log>/<algo>/<env>_N/<env>/vecnormalize.pkl``
    (a folder named after the model's stem, beside it); a script may save it directly beside the zip. The
    Zoo's place is tried first. Nothing is read here.
    """
    p = Path(model_path)
    stem = p.name[: -len(".zip")] if p.name.endswith(".zip") else p.name
    for cand in (p.parent / stem / VECNORMALIZE_NAME, p.parent / VECNORMALIZE_NAME):
        if cand.is_file():
            return cand
    return None


class _SavedObject:
    """What a ``vecnormalize.pkl`` holds in place of a class of SB3, Gymnasium or numpy's random module: its saved
    attributes only (built without the class, so none of its code runs)."""

    def __new__(cls, *args: Any, **kwargs: Any) -> _SavedObject:
        return object.__new__(cls)

    def __init__(self, *args: Any, **kwargs: Any) -> None:  # called as a reconstructor: nothing to do
        pass

    def __setstate__(self, state: Any) -> None:
        if isinstance(state, tuple) and len(state) == 2:  # (state, slotstate)
            state, slots = state
            if isinstance(slots, dict):
                self.__dict__.update(slots)
        if isinstance(state, dict):
            self.__dict__.update(state)


def _numpy_pickle_globals() -> dict[tuple[str, str], Any]:
    """The numpy callables a pickled array, dtype or scalar is rebuilt with (data only: they run no saved code).

    They are the ones numpy's own pickling names (``ndarray.__reduce__``: ``multiarray._reconstruct``; a scalar's:
    ``multiarray.scalar``), asked from numpy rather than read from its private module.
    """
    reconstruct = np.ndarray.__reduce__(np.zeros(0))[0]
    scalar = np.float64(0.0).__reduce__()[0]
    out: dict[tuple[str, str], Any] = {("numpy", "ndarray"): np.ndarray, ("numpy", "dtype"): np.dtype}
    for module in ("numpy.core.multiarray", "numpy._core.multiarray"):
        out[(module, "_reconstruct")] = reconstruct
        out[(module, "scalar")] = scalar
    return out


#: Classes a saved ``VecNormalize`` refers to that are read as :class:`_SavedObject` (their attributes only).
_VECNORMALIZE_CLASSES = {
    ("stable_baselines3.common.vec_env.vec_normalize", "VecNormalize"),
    ("stable_baselines3.common.running_mean_std", "RunningMeanStd"),
}


#: Modules whose classes a saved ``VecNormalize``'s spaces and random generators refer to, read likewise.
_VECNORMALIZE_DATA_MODULES = ("gymnasium.spaces.", "gym.spaces.", "numpy.random.")  # gym: SB3 < 2.0's files


class _VecNormalizeUnpickler(pickle.Unpickler):
    """An allow-list unpickler for ``vecnormalize.pkl``: it rebuilds numpy arrays, dtypes and scalars, builtin
    containers and numbers, and the attributes of the few classes a saved ``VecNormalize`` holds (SB3's
    ``VecNormalize`` and ``RunningMeanStd``, Gymnasium's spaces, numpy's random generators) without their code;
    any other global (``os.system``, ``builtins.eval``, ...) is refused before anything calls it."""

    def find_class(self, module: str, name: str) -> Any:
        allowed = _numpy_pickle_globals()
        if (module, name) in allowed:
            return allowed[(module, name)]
        if (module, name) == ("collections", "OrderedDict"):
            return collections.OrderedDict
        if (module, name) in _VECNORMALIZE_CLASSES or module.startswith(_VECNORMALIZE_DATA_MODULES):
            return type(name, (_SavedObject,), {"__module__": module})
        raise pickle.UnpicklingError(f"it refers to {module}.{name}, which a saved VecNormalize never holds: "
                                     "refused, nothing of it was run")


def read_vecnormalize(path: str | Path, n_obs: int) -> ObsNormalization | None:
    """The observation statistics of a saved SB3 ``VecNormalize`` (None if it does not normalize observations).

    Parameters
    ----------
    path : str or Path
        The ``vecnormalize.pkl`` file (``VecNormalize.save`` writes a pickle of the wrapper).
    n_obs : int
        Number of observation features the model takes; the statistics must have as many.

    Raises
    ------
    SosmcError
        The file cannot be read or unpickled, is not a VecNormalize, or its statistics do not have
        ``n_obs`` features; the message names the file.

    Notes
    -----
    The file is found beside a model, not named by the user (:func:`vecnormalize_beside`), so it is read as
    data only, by an allow-list unpickler that cannot run code: numpy arrays and numbers, and the saved
    attributes of ``VecNormalize`` and the classes it holds, rebuilt without those classes; a pickle that
    refers to anything else (a payload's ``os.system``, ``eval``, ...) is refused with :class:`SosmcError`
    before any of it runs.
    """
    p = Path(path)
    try:
        with p.open("rb") as fh:
            obj = _VecNormalizeUnpickler(fh).load()  # data only: it cannot run code (see the notes)
    except Exception as exc:  # unpickling raises many kinds
        raise SosmcError(f"{p}: cannot load the VecNormalize statistics ({one_line(exc)})") from exc
    rms = getattr(obj, "obs_rms", None)
    if type(obj).__name__ != "VecNormalize" or not hasattr(obj, "norm_obs") or rms is None:
        raise SosmcError(f"{p}: not a saved Stable-Baselines3 VecNormalize (got a {type(obj).__name__})")
    if not obj.norm_obs:
        return None
    mean = np.asarray(getattr(rms, "mean", None), dtype=np.float64).reshape(-1)
    var = np.asarray(getattr(rms, "var", None), dtype=np.float64).reshape(-1)
    if mean.shape != (n_obs,) or var.shape != (n_obs,) or not (np.all(np.isfinite(mean)) and np.all(var >= 0)):
        raise SosmcError(f"{p}: VecNormalize statistics of {mean.size} features (finite mean, var >= 0 needed) "
                         f"for a model of {n_obs} observations")
    return ObsNormalization(tuple(mean.tolist()), tuple(var.tolist()), float(obj.epsilon), float(obj.clip_obs), str(p))
