"""numba's on-disk cache under concurrent compilation (sosmc_gym._jit._lock_cache_index).

Two savers of different signatures of one kernel at the same time: without the lock the second one takes
the same data file and an entry is lost or, in the other interleaving, mapped to the other's code (the
segmentation faults of concurrent runs); with it both entries are intact.
"""

from __future__ import annotations

import os
import threading
import time

import pytest

pytest.importorskip("numba")

from numba.core.caching import IndexDataCacheFile

from sosmc_gym import _jit


def _race(tmp_path, monkeypatch, save) -> dict[str, object]:
    """Saver A pauses between reading and writing the index while saver B saves another key."""
    files = [IndexDataCacheFile(str(tmp_path), "kernel", ("stamp", 1)) for _ in range(2)]
    entered, gate = threading.Event(), threading.Event()
    original = IndexDataCacheFile._save_index

    def slow_save_index(self, overloads):
        if threading.current_thread().name == "A":
            entered.set()
            gate.wait(10)
        original(self, overloads)

    monkeypatch.setattr(IndexDataCacheFile, "_save_index", slow_save_index)
    a = threading.Thread(name="A", target=save, args=(files[0], "sig_float32", "code for float32"))
    b = threading.Thread(name="B", target=save, args=(files[1], "sig_float64", "code for float64"))
    a.start()
    assert entered.wait(10)
    b.start()
    time.sleep(0.3)  # B runs as far as it can while A holds its half-written entry
    gate.set()
    a.join(10)
    b.join(10)
    reader = IndexDataCacheFile(str(tmp_path), "kernel", ("stamp", 1))
    return {key: reader.load(key) for key in ("sig_float32", "sig_float64")}


def test_the_lock_is_installed():
    assert _jit.CACHE_INDEX_LOCKED
    assert getattr(IndexDataCacheFile.save, "sosmc_cache_lock", False)
    assert getattr(IndexDataCacheFile.load, "sosmc_cache_lock", False)
    assert _jit._lock_cache_index(IndexDataCacheFile)  # idempotent: not wrapped twice
    assert not getattr(IndexDataCacheFile.save.__wrapped__, "sosmc_cache_lock", False)


def test_concurrent_saves_keep_both_entries_with_the_lock(tmp_path, monkeypatch):
    got = _race(tmp_path, monkeypatch, IndexDataCacheFile.save)
    assert got == {"sig_float32": "code for float32", "sig_float64": "code for float64"}


def test_without_the_lock_the_race_loses_an_entry(tmp_path, monkeypatch):
    """The control: numba's own save in the same interleaving (so the test above can fail)."""
    got = _race(tmp_path, monkeypatch, IndexDataCacheFile.save.__wrapped__)
    assert got != {"sig_float32": "code for float32", "sig_float64": "code for float64"}


_LAYER_PROBE = (  # a parallel kernel of its own (not cached): the layer importing sosmc_gym chose
    "import numba, numpy as np\n"
    "import sosmc_gym\n"
    "@numba.njit(parallel=True)\n"
    "def f(a):\n"
    "    for i in numba.prange(a.shape[0]):\n"
    "        a[i] += 1.0\n"
    "f(np.zeros(64))\n"
    "print(numba.threading_layer())\n"
)


@pytest.mark.parametrize(("env_value", "expected"), [(None, "workqueue"), ("omp", "omp")])
def test_the_parallel_path_runs_on_numbas_own_threading_layer(env_value, expected):
    """No second OpenMP runtime beside torch's (it made torch up to 18x slower); a user's choice is kept."""
    import subprocess
    import sys

    env = {k: v for k, v in os.environ.items() if k != "NUMBA_THREADING_LAYER"}
    if env_value is not None:
        env["NUMBA_THREADING_LAYER"] = env_value
    out = subprocess.run([sys.executable, "-c", _LAYER_PROBE], capture_output=True, text=True, env=env, timeout=600)
    if out.returncode != 0 and env_value == "omp" and "threading layer" in out.stderr.lower():
        pytest.skip("numba's omp layer is not available on this machine")
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip().splitlines()[-1] == expected


def test_a_change_of_any_kernel_module_makes_the_package_cache_stale(tmp_path):
    """The cache stamp of the package's kernels holds the fingerprint of all kernel modules (not only its own)."""
    from sosmc_gym import _jit

    if not _jit.HAVE_NUMBA:
        pytest.skip("numba is not installed")

    assert _jit.CACHE_STAMP_FINGERPRINTED
    root = tmp_path / "pkg"
    (root / "sim").mkdir(parents=True)
    (root / "sim" / "a.py").write_text("from .._jit import njit\n")
    (root / "sim" / "b.py").write_text("x = 1\n")
    fp = _jit.kernel_sources_fingerprint(str(root))
    (root / "sim" / "b.py").write_text("x = 2\n")  # not a kernel module: no change
    assert _jit.kernel_sources_fingerprint(str(root)) == fp
    (root / "sim" / "a.py").write_text("from .._jit import njit  # edited\n")
    assert _jit.kernel_sources_fingerprint(str(root)) != fp
    # the package's kernels (in-tree cache or NUMBA_CACHE_DIR alike) get the fingerprint; other files do not
    from numba.core.caching import UserProvidedCacheLocator

    from sosmc_gym.sim import kernel

    fn = kernel.reward_terms.py_func
    ours = UserProvidedCacheLocator(fn, fn.__code__.co_filename).get_source_stamp()
    assert isinstance(ours, tuple)
    assert ours[1] == _jit.kernel_sources_fingerprint()
    alien = tmp_path / "alien.py"
    alien.write_text("def g():\n    return 1\n")
    ns: dict = {}
    exec(compile(alien.read_text(), str(alien), "exec"), ns)
    stamp = UserProvidedCacheLocator(ns["g"], str(alien)).get_source_stamp()
    assert not (isinstance(stamp, tuple) and len(stamp) == 2 and stamp[1] == _jit.kernel_sources_fingerprint())
