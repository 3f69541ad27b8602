"""Kernel warm-up of a fresh worker: load the compiled simulation kernels before the first task's clock starts."""

from __future__ import annotations


def warm_simulation_kernels() -> None:
    """Load the compiled simulation kernels in this process: one episode of each reference controller.

    numba loads a kernel's cached machine code on its first call (about a second in a fresh
    process, against a few hundredths of a second for a warm episode); a worker of a pool with
    a ``task_timeout`` calls this before its first task, so that the load is not counted
    against that task's clock (:attr:`LocalBackend.warmup`).
    """
    from ...controllers.base import AdaptiveSOSMC, Kelly
    from ...envs.evaluation import evaluate

    for controller in (AdaptiveSOSMC(), Kelly()):
        evaluate(controller, seed=0)
