"""The package's architecture, checked: layers import only downward, no module reads another's privates.

Layers, lowest first (a module may import its own layer and the layers below it):

0. ``sosmc_gym.errors``, ``sosmc_gym._jit``, ``sosmc_gym.files``, ``sosmc_gym.provenance``, ``sosmc_gym.argtypes``
   (base utilities)
1. ``sosmc_gym.sim``: parameters, dynamics, integrator, kernel, trajectories, metric (no gymnasium)
2. ``sosmc_gym.controllers``: the reference laws
3. ``sosmc_gym.envs``: the Gymnasium environments, wrappers, adapters, the episode runner
4. ``sosmc_gym.policies``: ILC and the trained-agent loader
5. ``sosmc_gym.bench``, ``sosmc_gym.baselines`` and ``sosmc_gym.deploy``: scenarios, leaderboard, reproduction,
   sweeps, training, export and the real-time runner
6. ``sosmc_gym.commands``, ``sosmc_gym.cli``: the command line
7. ``sosmc_gym`` (``__init__``): the public names and the registrations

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


def layer_of(module: str) -> int:
    best = max((p for p, _ in LAYERS if module == p or module.startswith(p + ".")), key=len)
    return dict(LAYERS)[best]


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
