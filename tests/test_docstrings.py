"""Docs that cannot drift: the env's Arguments table matches its signature; public kernels document parameters."""

import inspect
import re

import pytest

import sosmc_gym
from sosmc_gym import controllers
from sosmc_gym.envs.env import RTRobotEnv
from sosmc_gym.sim import dynamics, integrate, params, trajectories


def _arguments_table(doc: str) -> dict[str, str]:
    section = doc.split("## Arguments", 1)[1].split("##", 1)[0]
    rows = {}
    for line in section.splitlines():
        cells = [c.strip() for c in line.strip().strip("|").split("|")]
        if len(cells) >= 3 and cells[0] not in ("Parameter", "") and not set(cells[0]) <= {"-"}:
            rows[cells[0]] = cells[2]
    return rows


def _norm(value: object) -> str:
    return repr(value).replace("'", '"')


def test_env_arguments_table_matches_signature():
    table = _arguments_table(RTRobotEnv.__doc__)
    sig = inspect.signature(RTRobotEnv.__init__)
    names = [n for n in sig.parameters if n != "self"]
    assert sorted(table) == sorted(names), "every constructor argument has one row"
    for name in names:
        default = sig.parameters[name].default
        documented = table[name]
        assert documented == _norm(default), f"{name}: table says {documented}, signature {default!r}"


PUBLIC_MODULES = [dynamics, integrate, trajectories, params, controllers.regressors, controllers.laws]


def _documented_functions():
    for mod in PUBLIC_MODULES:
        for name, obj in vars(mod).items():
            func = getattr(obj, "py_func", obj)
            if name.startswith("_") or not inspect.isfunction(func) or func.__module__ != mod.__name__:
                continue
            doc = inspect.getdoc(func) or ""
            if "Parameters\n----------" in doc:
                yield f"{mod.__name__}.{name}", func, doc


@pytest.mark.parametrize(("qualname", "func", "doc"), list(_documented_functions()), ids=lambda v: str(v)[:60])
def test_numpydoc_parameters_are_all_documented(qualname, func, doc):
    section = doc.split("Parameters\n----------", 1)[1]
    for sep in ("Returns\n", "Notes\n", "References\n", "Examples\n"):
        section = section.split(sep, 1)[0]
    documented = set()
    for line in section.splitlines():
        m = re.match(r"^(\w[\w, ]*) :", line)
        if m:
            documented |= {n.strip() for n in m.group(1).split(",")}
        m2 = re.match(r"^\*\*(\w+)$", line.strip())
        if m2:
            documented.add(m2.group(1))
    params_ = [p for p in inspect.signature(func).parameters if p != "self"]
    missing = [p for p in params_ if p not in documented]
    assert not missing, f"{qualname}: undocumented parameters {missing}"


def test_every_public_function_has_a_docstring():
    for mod in [*PUBLIC_MODULES, sosmc_gym.sim.metrics, sosmc_gym.envs.evaluation]:
        for name, obj in vars(mod).items():
            func = getattr(obj, "py_func", obj)
            if not name.startswith("_") and inspect.isfunction(func) and func.__module__ == mod.__name__:
                assert inspect.getdoc(func), f"{mod.__name__}.{name} has no docstring"
