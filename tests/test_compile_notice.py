"""The first-run compilation notice (issue 17): printed once, on stderr, only when a kernel is about to compile.

Each case runs a fresh Python process on its own ``NUMBA_CACHE_DIR`` and calls one small kernel of the package
(numba compiles it on a cache miss, loads it on a hit): a fresh cache prints the notice, a warm one does not, and
with the installation's marker written (:func:`sosmc_gym._jit.mark_compiled`) a compilation is not announced.
"""

from __future__ import annotations

import os
import subprocess
import sys

import pytest

pytest.importorskip("numba")

from sosmc_gym import _jit

SNIPPET = """
import numpy as np
from sosmc_gym.controllers.adaptation import clipped_theta_hat_dot_into
out = np.zeros(3)
clipped_theta_hat_dot_into(np.ones((2, 3)), 1.0, 1.0, np.ones(3), np.ones(20), out)
print("ran")
"""


def _run(cache, code: str = SNIPPET) -> subprocess.CompletedProcess:
    env = {k: v for k, v in os.environ.items() if k != _jit.NOTICE_ENV}
    env.update(NUMBA_CACHE_DIR=str(cache), SOSMC_GYM_DISABLE_JIT="0")
    return subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env, timeout=300,
                          check=False)  # fmt: skip


def _cache_dirs(tmp_path, monkeypatch) -> list[str]:
    """The folders numba caches the kernels in with ``NUMBA_CACHE_DIR=tmp_path`` (numba's config, as a child's)."""
    import numba

    monkeypatch.setattr(numba.config, "CACHE_DIR", str(tmp_path))
    dirs = _jit.kernel_cache_dirs()
    assert all(d.startswith(str(tmp_path) + os.sep) for d in dirs)
    return dirs


def test_a_fresh_cache_announces_a_warm_one_does_not(tmp_path, monkeypatch):
    first = _run(tmp_path)
    assert first.returncode == 0, first.stderr
    notice = _jit.COMPILE_NOTICE.format(dir=" and ".join(_cache_dirs(tmp_path, monkeypatch)))
    assert first.stderr.count(notice) == 1  # once, on stderr
    assert notice not in first.stdout
    assert "ran" in first.stdout
    second = _run(tmp_path)  # the kernel is in numba's cache now: nothing compiles
    assert second.returncode == 0, second.stderr
    assert "compiling the simulation kernels" not in second.stderr


def test_the_marker_silences_it(tmp_path):
    code = "from sosmc_gym import _jit; _jit.mark_compiled(); print(_jit.kernels_cached())"
    marked = _run(tmp_path, code)
    assert marked.returncode == 0, marked.stderr
    assert marked.stdout.strip() == "True", marked.stderr
    assert any(p.name.startswith("sosmc_gym-kernels-") for p in tmp_path.rglob("*"))
    run = _run(tmp_path)  # compiles (a fresh numba cache), but this installation was warmed up here before
    assert run.returncode == 0, run.stderr
    assert "compiling the simulation kernels" not in run.stderr


def test_the_marker_is_keyed_by_version_and_machine(tmp_path, monkeypatch):
    dirs = _cache_dirs(tmp_path, monkeypatch)
    path = _jit.compile_marker()
    assert path is not None
    assert os.path.dirname(path) == dirs[0]  # beside the env's kernels in numba's cache
    assert not _jit.kernels_cached()
    _jit.mark_compiled()
    assert _jit.kernels_cached()
    monkeypatch.setattr(_jit, "_cpu_key", lambda: "another cpu")
    assert _jit.compile_marker() != path
    assert not _jit.kernels_cached()
