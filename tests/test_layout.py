"""The package's architecture, checked: layers import only downward, no module reads another's privates.

Layers, lowest first (a module may import its own layer and the layers below it):

0. ``sosmc_gym.errors``, ``sosmc_gym._jit``, ``sosmc_gym.files``, ``sosmc_gym.provenance``, ``sosmc_gym.argtypes``,
   ``sosmc_gym.tables`` (base utilities)
1. ``sosmc_gym.sim``: parameters, dynamics, integrator, kernel, trajectories, metric (no gymnasium)
2. ``sosmc_gym.controllers``: the reference laws
3. ``sosmc_gym.envs``: the Gymnasium environments, wrappers, adapters, the episode runner
4. ``sosmc_gym.policies``: ILC and the trained-agent loader
5. ``sosmc_gym.bench``, ``sosmc_gym.baselines`` and ``sosmc_gym.deploy``: scenarios, leaderboard, reproduction,
   sweeps, training, export and the real-time runner
6. ``sosmc_gym.commands``, ``sosmc_gym.cli``: the command line
7. ``sosmc_gym`` (``__init__``): the public names and the registrations

Layer 5 is ordered itself, by sub-layer (:data:`BENCH_SUBLAYERS`, lowest first; a module of layer 5 may import
its own sub-layer and those below it):

0. ``bench.scenarios``, ``bench.stats``, ``bench.backends``, ``bench.plotting``, ``bench.reference_sim``: the
   scenario suite, the statistics, the execution backends, the plots, the reference simulation
1. ``bench.suite2``, ``bench.export``: the batched suite 2.0 runner and its scoring; result files
2. ``bench.tuning``, ``bench.sweep.spec``: the tuning objective; the sweep's spec (read by ``train --context``)
3. ``bench.leaderboard``, ``bench.reproduce``: the leaderboards; the paper's reproduction
4. ``baselines``, ``bench.atlas``, ``deploy``: training and evaluation of the agents; the robustness atlas;
   export and the real-time runner
5. ``bench.sweep``: multi-seed training sweeps (they run ``baselines.train``)

No module imports a higher layer by name either: a string literal naming a ``sosmc_gym`` module of a higher
layer (or sub-layer) passed to ``importlib.util.find_spec``, ``importlib.import_module`` or ``__import__`` is
refused like an import statement.

The check is static (the ``ast`` of every module, lazy imports inside functions included), so an import
that only runs on some code path cannot hide from it.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
PKG = ROOT / "sosmc_gym"
BASELINES = ROOT / "baselines"

#: (prefix, layer); the longest matching prefix wins.
LAYERS: tuple[tuple[str, int], ...] = (
    ("sosmc_gym.errors", 0),
    ("sosmc_gym._jit", 0),
    ("sosmc_gym.files", 0),
    ("sosmc_gym.provenance", 0),
    ("sosmc_gym.argtypes", 0),
    ("sosmc_gym.tables", 0),
    ("sosmc_gym.sim", 1),
    ("sosmc_gym.controllers", 2),
    ("sosmc_gym.envs", 3),
    ("sosmc_gym.policies", 4),
    ("sosmc_gym.bench", 5),
    ("sosmc_gym.baselines", 5),
    ("sosmc_gym.deploy", 5),
    ("sosmc_gym.commands", 6),
    ("sosmc_gym.cli", 6),
    ("sosmc_gym", 7),
)


#: Sub-layers of layer 5 (prefix, rank), lowest first; the longest matching prefix wins (see the module docstring).
BENCH_SUBLAYERS: tuple[tuple[str, int], ...] = (
    ("sosmc_gym.bench", 0),
    ("sosmc_gym.bench.scenarios", 0),
    ("sosmc_gym.bench.stats", 0),
    ("sosmc_gym.bench.backends", 0),
    ("sosmc_gym.bench.plotting", 0),
    ("sosmc_gym.bench.reference_sim", 0),
    ("sosmc_gym.bench.suite2", 1),
    ("sosmc_gym.bench.export", 1),
    ("sosmc_gym.bench.tuning", 2),
    ("sosmc_gym.bench.sweep.spec", 2),
    ("sosmc_gym.bench.leaderboard", 3),
    ("sosmc_gym.bench.reproduce", 3),
    ("sosmc_gym.baselines", 4),
    ("sosmc_gym.bench.atlas", 4),
    ("sosmc_gym.deploy", 4),
    ("sosmc_gym.bench.sweep", 5),
)


def _longest(table: tuple[tuple[str, int], ...], module: str) -> int | None:
    found = [p for p, _ in table if module == p or module.startswith(p + ".")]
    return dict(table)[max(found, key=len)] if found else None


def layer_of(module: str) -> int:
    layer = _longest(LAYERS, module)
    assert layer is not None, module
    return layer


def rank_of(module: str) -> tuple[int, int]:
    """(layer, sub-layer) of a module; the sub-layer is 0 outside layer 5."""
    layer = layer_of(module)
    sub = _longest(BENCH_SUBLAYERS, module) if layer == 5 else 0
    assert sub is not None, f"{module}: add it to BENCH_SUBLAYERS"
    return layer, sub


def _modules() -> list[tuple[str, Path]]:
    out = []
    for base, dotted in ((PKG, "sosmc_gym"), (BASELINES, "sosmc_gym.baselines")):
        for path in sorted(base.rglob("*.py")):
            rel = path.relative_to(base).with_suffix("")
            parts = [p for p in rel.parts if p != "__init__"]
            out.append((".".join([dotted, *parts]), path))
    return out


MODULES = _modules()


def _resolve(module: str, path: Path, node: ast.ImportFrom) -> str:
    if node.level == 0:
        return node.module or ""
    base = module.split(".")
    if path.name != "__init__.py":
        base = base[:-1]
    base = base[: len(base) - (node.level - 1)]
    return ".".join(base + ([node.module] if node.module else []))


def _imports(module: str, path: Path) -> list[tuple[str, list[str], int]]:
    """(imported module, imported names, line) of every import statement in the file."""
    tree = ast.parse(path.read_text(), filename=str(path))
    out = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            out += [(a.name, [], node.lineno) for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            out.append((_resolve(module, path, node), [a.name for a in node.names], node.lineno))
    return out


def _internal(target: str) -> bool:
    return target == "sosmc_gym" or target.startswith("sosmc_gym.")


@pytest.mark.parametrize(("module", "path"), MODULES, ids=[m for m, _ in MODULES])
def test_imports_only_downward(module: str, path: Path) -> None:
    own = layer_of(module)
    bad = []
    for target, names, line in _imports(module, path):
        if not _internal(target):
            continue
        # "from sosmc_gym.x import y" may import a submodule y: judge the deepest module named
        targets = [f"{target}.{n}" if f"{target}.{n}" in dict(MODULES) else target for n in names] or [target]
        for t in targets:
            if t == "sosmc_gym" and names == ["__version__"]:
                continue  # the version string is data, not a dependency on the public layer
            if layer_of(t) > own:
                bad.append(f"line {line}: {t} (layer {layer_of(t)})")
    assert not bad, f"{module} (layer {own}) imports a higher layer: {bad}"


LAYER5 = [(m, p) for m, p in MODULES if layer_of(m) == 5]


@pytest.mark.parametrize(("module", "path"), LAYER5, ids=[m for m, _ in LAYER5])
def test_benchmark_layer_imports_only_downward(module: str, path: Path) -> None:
    """Within layer 5, a module imports only its own sub-layer and those below (:data:`BENCH_SUBLAYERS`)."""
    own = rank_of(module)
    bad = []
    for target, names, line in _imports(module, path):
        if not _internal(target):
            continue
        targets = [f"{target}.{n}" if f"{target}.{n}" in dict(MODULES) else target for n in names] or [target]
        bad += [f"line {line}: {t} (sub-layer {rank_of(t)[1]})" for t in targets
                if layer_of(t) == 5 and rank_of(t) > own]  # fmt: skip
    assert not bad, f"{module} (sub-layer {own[1]}) imports a higher sub-layer: {bad}"


#: Calls that import (or locate) a module named by a string.
DYNAMIC_IMPORTS = {"find_spec", "import_module", "__import__"}


def _imports_by_name(tree: ast.AST) -> list[tuple[str, int]]:
    """(module named, line) of every ``find_spec`` / ``import_module`` / ``__import__`` call with a literal name."""
    out = []
    for node in ast.walk(tree):
        if not isinstance(node, ast.Call) or not node.args:
            continue
        f = node.func
        name = f.attr if isinstance(f, ast.Attribute) else f.id if isinstance(f, ast.Name) else None
        arg = node.args[0]
        if name in DYNAMIC_IMPORTS and isinstance(arg, ast.Constant) and isinstance(arg.value, str):
            out.append((arg.value, node.lineno))
    return out


def test_import_by_name_check_finds_each_form() -> None:
    """The check below is not vacuous: it sees each call form (the one policies/agents.py used included)."""
    src = ("importlib.util.find_spec('sosmc_gym.baselines')\nimportlib.import_module('sosmc_gym.cli')\n"
           "__import__('sosmc_gym.commands')\nfind_spec('ray')\nimport_module(name)\nspec.find_spec()\n")
    assert _imports_by_name(ast.parse(src)) == [("sosmc_gym.baselines", 1), ("sosmc_gym.cli", 2),
                                                ("sosmc_gym.commands", 3), ("ray", 4)]
    assert rank_of("sosmc_gym.baselines") > rank_of("sosmc_gym.policies.agents.manifest")


@pytest.mark.parametrize(("module", "path"), MODULES, ids=[m for m, _ in MODULES])
def test_no_import_by_name_of_a_higher_layer(module: str, path: Path) -> None:
    """No module reaches a higher layer (or sub-layer) by a string (``find_spec("sosmc_gym.baselines")``)."""
    own = rank_of(module)
    bad = [f"line {line}: {name} {rank_of(name)}"
           for name, line in _imports_by_name(ast.parse(path.read_text(), filename=str(path)))
           if _internal(name) and rank_of(name) > own]  # fmt: skip
    assert not bad, f"{module} {own} names a higher layer's module: {bad}"


@pytest.mark.parametrize(("module", "path"), MODULES, ids=[m for m, _ in MODULES])
def test_no_private_names_of_other_modules(module: str, path: Path) -> None:
    """``from x import _name`` and ``x._name`` on an imported sosmc_gym module are refused."""
    tree = ast.parse(path.read_text(), filename=str(path))
    aliases: dict[str, str] = {}
    bad = []
    for target, names, line in _imports(module, path):
        if _internal(target):
            bad += [f"line {line}: from {target} import {n}" for n in names
                    if n.startswith("_") and not n.startswith("__") and target != module]  # fmt: skip
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom):
            tgt = _resolve(module, path, node)
            for a in node.names:
                full = f"{tgt}.{a.name}"
                if full in dict(MODULES):
                    aliases[a.asname or a.name] = full
        elif isinstance(node, ast.Import):
            for a in node.names:
                if _internal(a.name):
                    aliases[a.asname or a.name.split(".")[0]] = a.name if a.asname else a.name.split(".")[0]
    for node in ast.walk(tree):
        if (isinstance(node, ast.Attribute) and isinstance(node.value, ast.Name) and node.value.id in aliases
                and node.attr.startswith("_") and not node.attr.startswith("__") and aliases[node.value.id] != module):
            bad.append(f"line {node.lineno}: {node.value.id}.{node.attr}")
    assert not bad, f"{module} reads private names of other modules: {bad}"


def test_every_package_folder_is_installed() -> None:
    """pyproject's explicit package list names every package folder (else the wheel would lack it)."""
    tomllib = pytest.importorskip("tomllib")  # Python >= 3.11
    cfg = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]
    listed = set(cfg["packages"])
    found = {m for m, p in MODULES if p.name == "__init__.py"}
    assert listed == found, f"missing from pyproject: {sorted(found - listed)}; not packages: {sorted(listed - found)}"
    assert cfg["package-dir"] == {"sosmc_gym.baselines": "baselines"}


def test_nothing_finds_files_through_the_source_tree() -> None:
    """No module climbs out of the package with ``Path(__file__).parent.parent`` (a wheel has no checkout)."""
    bad = [str(p.relative_to(ROOT)) for _, p in MODULES if "parent.parent" in p.read_text()]
    assert not bad, bad


#: Underscore names that are public API of their owners (namedtuple methods, gymnasium's np_random seeding,
#: the standard library's documented ``os._exit``).
PUBLIC_UNDERSCORE = {"_replace", "_asdict", "_fields", "_make", "_np_random", "_np_random_seed", "_exit"}


def _own_private_names(tree: ast.AST) -> set[str]:
    """Private names a module defines itself (module level, or any class body in it)."""
    names = set()
    for node in ast.walk(tree):
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef)):
            names.add(node.name)
        elif isinstance(node, (ast.Assign, ast.AnnAssign)):
            targets = node.targets if isinstance(node, ast.Assign) else [node.target]
            for t in targets:
                for sub in ast.walk(t):
                    if isinstance(sub, ast.Attribute) and isinstance(sub.value, ast.Name) and sub.value.id == "self":
                        names.add(sub.attr)
                    elif isinstance(sub, ast.Name):
                        names.add(sub.id)
    return {n for n in names if n.startswith("_")}


@pytest.mark.parametrize(("module", "path"), MODULES, ids=[m for m, _ in MODULES])
def test_no_private_attributes_of_other_objects(module: str, path: Path) -> None:
    """``obj._name`` is read only where ``obj`` is ``self``/``cls`` or the name is this module's own.

    An env's private state (``env.unwrapped._kk``) read from a renderer or a runner is a hidden
    coupling: such readers use a public accessor instead.
    """
    tree = ast.parse(path.read_text(), filename=str(path))
    own = _own_private_names(tree)
    bad = []
    for node in ast.walk(tree):
        if not (isinstance(node, ast.Attribute) and node.attr.startswith("_") and not node.attr.startswith("__")):
            continue
        if isinstance(node.value, ast.Name) and node.value.id in ("self", "cls"):
            continue
        if node.attr in own or node.attr in PUBLIC_UNDERSCORE:
            continue
        bad.append(f"line {node.lineno}: {ast.unparse(node)}")
    assert not bad, f"{module} reads private attributes of other objects: {bad}"


def _dangerous_calls(tree: ast.AST) -> list[str]:
    """Calls of ``eval``/``exec``/``os.system`` and any call with ``shell=True`` in ``tree``."""
    bad = []
    for node in ast.walk(tree):
        if not isinstance(node, ast.Call):
            continue
        f = node.func
        owner = f.value.id if isinstance(f, ast.Attribute) and isinstance(f.value, ast.Name) else None
        if isinstance(f, ast.Name) and f.id in ("eval", "exec"):
            bad.append(f"line {node.lineno}: {f.id}(...)")
        elif isinstance(f, ast.Attribute) and (owner, f.attr) in (("os", "system"), ("builtins", "eval"),
                                                                   ("builtins", "exec")):
            bad.append(f"line {node.lineno}: {owner}.{f.attr}(...)")
        for kw in node.keywords:
            if kw.arg == "shell" and not (isinstance(kw.value, ast.Constant) and kw.value.value is False):
                bad.append(f"line {node.lineno}: {ast.unparse(f)}(..., shell={ast.unparse(kw.value)})")
    return bad


def test_dangerous_call_check_finds_each_form() -> None:
    """The check below is not vacuous: it flags every form it looks for, and not their safe cousins."""
    src = ("eval('1')\nexec('x=1')\nos.system('ls')\nsubprocess.run('ls', shell=True)\nbuiltins.eval('1')\n"
           "subprocess.Popen(cmd, shell=flag)\nsubprocess.run(['ls'], shell=False)\nmodel.eval()\nre.compile('x')\n")
    assert [b.split(":")[0] for b in _dangerous_calls(ast.parse(src))] == [f"line {i}" for i in (1, 2, 3, 4, 5, 6)]


@pytest.mark.parametrize(("module", "path"), MODULES, ids=[m for m, _ in MODULES])
def test_no_eval_exec_system_or_shell(module: str, path: Path) -> None:
    """No module calls ``eval``, ``exec`` or ``os.system``, or passes ``shell=True`` to anything.

    Policy specs, option values and file names reach subprocesses and imports; none of them is
    ever evaluated as code or handed to a shell.
    """
    bad = _dangerous_calls(ast.parse(path.read_text(), filename=str(path)))
    assert not bad, f"{module} evaluates code or runs a shell: {bad}"
