"""Shared test helpers."""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager
from typing import Any

#: Ray's temp dir for the tests (kept under /tmp, apart from any user runtime).
RAY_TEMP = "/tmp/ray_sosmc_tests"


@contextmanager
def local_ray_runtime(ray: Any) -> Iterator[Any]:
    """A private local Ray runtime (2 CPUs, no dashboard), always shut down afterwards."""
    if ray.is_initialized():  # pragma: no cover - another module's runtime
        ray.shutdown()
    ray.init(address="local", num_cpus=2, include_dashboard=False, _temp_dir=RAY_TEMP, log_to_driver=False,
             configure_logging=False)
    try:
        yield ray
    finally:
        ray.shutdown()
