"""RL Baselines3 Zoo hyperparameter files for the sosmc-gym ids, shipped as package data.

One YAML file per algorithm (``ppo.yml``, ``sac.yml``, ``td3.yml``) in the Zoo's format: the top-level keys are
env ids (``RTRobot-v0``, ``RTRobotRigid-v0``, ``RTRobotResidual-v0``), each holding the Zoo's keys
(``n_envs``, ``n_timesteps``, ``policy``, ``env_kwargs``, ``env_wrapper``, ``policy_kwargs``, ``noise_type``,
...) and the SB3 constructor arguments. The values come from :mod:`sosmc_gym.baselines.hyperparams` (the
training script's table, the shipped agents' settings), the ``env_kwargs`` are its training reward.

Usage (the Zoo installed, ``pip install "sosmc-gym[zoo]"``)::

    python -m rl_zoo3.train --algo ppo --env RTRobotResidual-v0 --gym-packages sosmc_gym \
        -conf "$(python -c 'import sosmc_gym.zoo as z; print(z.hyperparams_path("ppo"))')"

>>> from sosmc_gym.zoo import hyperparams_path
>>> hyperparams_path("ppo").name
'ppo.yml'
"""

from __future__ import annotations

from pathlib import Path

from ..errors import SosmcError

#: The algorithms with a shipped file.
ALGOS = ("ppo", "sac", "td3")
#: The env ids every file covers.
ENV_IDS = ("RTRobot-v0", "RTRobotRigid-v0", "RTRobotResidual-v0")


def hyperparams_path(algo: str) -> Path:
    """The shipped RL Zoo hyperparameter file of ``algo``, for ``python -m rl_zoo3.train -conf PATH``.

    Parameters
    ----------
    algo : str
        ``"ppo"``, ``"sac"`` or ``"td3"`` (case-insensitive).

    Returns
    -------
    Path
        The YAML file inside the installed package.

    Raises
    ------
    SosmcError
        For an algorithm without a shipped file (the message lists the available ones).
    """
    name = algo.lower() if isinstance(algo, str) else algo
    if name not in ALGOS:
        raise SosmcError(f"Unknown algorithm {algo!r}. Available: {list(ALGOS)}")
    return Path(__file__).resolve().parent / f"{name}.yml"


__all__ = ["ALGOS", "ENV_IDS", "hyperparams_path"]
