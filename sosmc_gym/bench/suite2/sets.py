r"""Suite 2.0: named, versioned distributions of tasks (contexts) and the tracks that score them.

A benchmark that measures generalization must say what a policy may train on and what it is tested
on (as CARL, Procgen and Meta-World do). Suite 2.0 defines, from the context space of
:mod:`sosmc_gym.sim.context`:

- ``train``: the distribution agents may train on, a :class:`~sosmc_gym.sim.context.ContextSpace`
  (counter-clockwise circles starting at phase 0, plants and estimates around the nominal).
  :func:`sample_train` draws from it with any seed in ``0 .. 2**32 - 1``;
- ``validation``: a fixed seeded sample of ``train`` (64 draws), for checkpoint selection;
- three disjoint **test sets** of 64 seeded draws each:
  ``interpolation`` (new draws inside the train ranges), ``extrapolation`` (every draw has at least one
  feature beyond its train range: heavier payloads, slower electrics, faster mechanics, larger initial-
  estimate errors either way, more viscous or Coulomb friction, a sinusoidal load) and ``unseen_paths``
  (clockwise circles, other start phases, larger-and-faster and smaller-and-slower circles, figure
  eights, ellipses; plants from the train ranges);
- ``nominal``: the paper's benchmark task (SPEC sections 1 to 5), one draw;
- ``repeat``: 4 seeded draws of ``train`` with the period fixed at 2 s, on which policies that learn across
  repeated trials of the very task (the ILC) are scored besides ``nominal`` (few, and 400 samples long:
  re-learning the ILC costs about 5 s per draw of 400 samples, its identification grows with the square of
  the length and its update with the cube).

**Seed streams.** A set is a list of components, each a ContextSpace sampled with its own seed
(:meth:`~sosmc_gym.sim.context.ContextSpace.sample`: one PCG64 stream per feature, keyed by the seed and
the feature's name). Every seed of the held-out sets is at least :data:`RESERVED_SEED_BASE` ``= 2**32``;
:func:`sample_train` refuses those, so no training run that samples through it can draw a held-out
stream. Draw ``j`` of a set is run with env seed ``j`` (the sets are noise-free: it only matters to a
policy that reads the env's random state).

**Sizing: the reference policy never fails on a held-out set.** Every draw's score is relative to
adaptive SOSMC (gamma = 100) on that draw, and a run fails when its last-revolution RMS exceeds 1 mm
(SPEC section 8), so a test set must not hold a draw on which SOSMC itself fails. The ranges were sized
by running SOSMC on single-feature extremes (``python -m sosmc_gym.bench.suite2.sets --check`` prints
each set's worst draw); measured with the batched evaluation of :mod:`sosmc_gym.bench.suite2.batch`:
nominal 71 um; payload +12 kg 133 um; ``tau_e`` 6 / 8 ms 148 / 190 um; ``tau_m`` 4 ms 250 um; alpha 0.5 /
2 / 4: 369 / 513 / 1022 um, and 0.25 diverges; viscous friction (10, 3) 367 um, (20, 5) 557 um; Coulomb
(5, 2) 189 um, (10, 4) 363 um; sinusoidal load (10 N, 4 N m) at 3 Hz 561 um; clockwise 71 um (the
symmetry of SPEC 8); period 1.5 / 1.2 s 293 / 717 um, 1.0 s diverges; radius 0.35 m at x_c 0.6 m 206 um;
a measurement delay of one sample 7.9 mm (so **no set has a delay**: SPEC 8). Combined draws compound,
so every range stops well inside these limits; ``tests/test_suite2_sets.py`` runs SOSMC on every draw of
every held-out set and checks that none fails (the worst is printed by ``--check``). ``Ts`` is 0.01 s
and ``u_max`` the default in every set (the batched controller kernels share one ``Ts``).

Tracks (:data:`TRACKS`): ``generalization`` (the headline) over the three test sets, ``nominal`` over the
nominal task alone, ``repeat`` over ``nominal`` and ``repeat``.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from functools import cached_property
from typing import Any

from ...errors import SosmcError
from ...sim.context import Context, ContextSpace, LogUniform, Uniform

#: Version of the suite-2.0 distributions: bump it when a range, a seed or a component changes.
SUITE2_VERSION = "2.0"

#: Seeds of the held-out sets start here; :func:`sample_train` takes seeds below it only.
RESERVED_SEED_BASE = 2**32

#: Test sets (held out from training and selection).
TEST_SETS = ("interpolation", "extrapolation", "unseen_paths")

#: Tracks: name -> the sets they score, the headline first.
TRACKS: dict[str, tuple[str, ...]] = {
    "generalization": TEST_SETS,
    "nominal": ("nominal",),
    "repeat": ("nominal", "repeat"),
}

#: What each track measures.
TRACK_DESCRIPTIONS = {
    "generalization": "one-shot policies on the held-out test sets (the headline)",
    "nominal": "the paper's benchmark task alone (SPEC sections 1 to 5)",
    "repeat": "policies may learn across repeated trials of the very task before they are scored "
              "(the re-learned ILC's home; its number of trials is reported)",
}  # fmt: skip

_TWO_PI = 2.0 * math.pi

#: The plant, estimate and start ranges of ``train`` (every feature not named keeps the nominal value).
TRAIN_PLANT: dict[str, Any] = {
    "payload": Uniform(0.0, 4.0),
    "theta2": Uniform(4.6, 5.4),
    "theta3": Uniform(8.3, 9.4),
    "alpha": Uniform(0.7, 1.5),
    "motor_r.tau_e": LogUniform(1.5e-3, 3.5e-3),
    "motor_phi.tau_e": LogUniform(1.5e-3, 3.5e-3),
    "motor_r.tau_m": LogUniform(6e-3, 13e-3),
    "motor_phi.tau_m": LogUniform(6e-3, 13e-3),
    "friction_r.F_v": Uniform(0.0, 4.0),
    "friction_phi.F_v": Uniform(0.0, 1.0),
    "friction_r.F_c": Uniform(0.0, 2.0),
    "friction_phi.F_c": Uniform(0.0, 0.8),
    "disturbance_r.d0": Uniform(-5.0, 5.0),
    "disturbance_phi.d0": Uniform(-2.0, 2.0),
    "dq0.r": Uniform(-0.005, 0.005),
    "dq0.phi": Uniform(-0.01, 0.01),
}

#: The path ranges of ``train``: counter-clockwise circles starting at phase 0.
TRAIN_PATH: dict[str, Any] = {
    "path.radius": Uniform(0.18, 0.28),
    "path.x_c": Uniform(0.45, 0.55),
    "path.y_c": Uniform(-0.05, 0.05),
    "path.period": Uniform(1.8, 2.4),
}


def _space(overrides: Mapping[str, Any] | None = None, path: Mapping[str, Any] | None = None,
           kind: str = "circle") -> ContextSpace:  # fmt: skip
    """The train space with ``overrides`` (feature -> range or value) and, for another path kind, ``path``."""
    ranges: dict[str, Any] = {**TRAIN_PLANT}
    if kind == "circle":
        ranges.update(TRAIN_PATH)
    else:
        ranges["path.kind"] = kind
    ranges.update(path or {})
    ranges.update(overrides or {})
    return ContextSpace(ranges)


@dataclass(frozen=True)
class Component:
    """One stratum of a set: ``n`` draws of ``space`` with ``seed``."""

    name: str
    space: ContextSpace
    n: int
    seed: int
    note: str = ""

    def draws(self) -> list[Context]:
        """The component's contexts (deterministic)."""
        return self.space.sample(self.n, self.seed)

    def to_dict(self) -> dict[str, Any]:
        """JSON form: name, n, seed, note, the ranged features and the base context (:meth:`ContextSpace.to_dict`)."""
        d = self.space.to_dict()
        return {"name": self.name, "n": self.n, "seed": self.seed, "note": self.note, "ranges": d["ranges"],
                "base": d["base"]}  # fmt: skip


@dataclass(frozen=True)
class Draw:
    """Draw ``index`` of set ``set_name``: its component (stratum), its context and its env seed."""

    set_name: str
    index: int
    component: str
    context: Context
    seed: int

    @property
    def name(self) -> str:
        """``"<set>/<index>"``."""
        return f"{self.set_name}/{self.index}"


@dataclass(frozen=True)
class DrawSet:
    """A named, versioned, seeded set of draws (the union of its components, in order).

    Attributes
    ----------
    name : str
    role : str
        ``"test"`` (held out), ``"validation"``, ``"benchmark"`` (nominal) or ``"repeat"``.
    seed : int
        The set's seed (its components use ``seed + j``).
    components : tuple of Component
    description : str
    """

    name: str
    role: str
    seed: int
    components: tuple[Component, ...]
    description: str
    version: str = SUITE2_VERSION

    @property
    def n_draws(self) -> int:
        """Number of draws."""
        return sum(c.n for c in self.components)

    @cached_property
    def draws(self) -> tuple[Draw, ...]:
        """Every draw, component by component (env seed = index in the set)."""
        out = []
        for comp in self.components:
            for ctx in comp.draws():
                out.append(Draw(self.name, len(out), comp.name, ctx, len(out)))
        return tuple(out)

    def to_dict(self) -> dict[str, Any]:
        """JSON form: ``n_draws``, ``seed``, ``ranges`` (component -> ranged features), role, version,
        description and the components in full."""
        return {
            "n_draws": self.n_draws, "seed": self.seed, "version": self.version, "role": self.role,
            "description": self.description,
            "ranges": {c.name: c.space.to_dict()["ranges"] for c in self.components},
            "components": [c.to_dict() for c in self.components],
        }  # fmt: skip


def _seed(i: int) -> int:
    return RESERVED_SEED_BASE + 1000 * i


#: The train distribution (a ContextSpace; sample it with :func:`sample_train`).
TRAIN_SPACE = _space()


def _components(seed: int, parts: list[tuple[str, ContextSpace, int, str]]) -> tuple[Component, ...]:
    return tuple(Component(name, space, n, seed + j, note) for j, (name, space, n, note) in enumerate(parts))


def _build_sets() -> dict[str, DrawSet]:
    both = ("motor_r", "motor_phi")
    extrap = [
        ("heavy_payload", _space({"payload": Uniform(6.0, 12.0)}), 8, "payload 6 to 12 kg (train: 0 to 4)"),
        ("slow_electrics", _space({f"{m}.tau_e": LogUniform(4.5e-3, 6.5e-3) for m in both}), 8,
         "tau_e 4.5 to 6.5 ms on both motors (train: 1.5 to 3.5)"),
        ("fast_mechanics", _space({f"{m}.tau_m": LogUniform(4e-3, 5e-3) for m in both}), 8,
         "tau_m 4 to 5 ms on both motors (train: 6 to 13)"),
        ("low_estimate", _space({"alpha": Uniform(0.5, 0.62)}), 8, "alpha 0.5 to 0.62 (train: 0.7 to 1.5)"),
        ("high_estimate", _space({"alpha": Uniform(1.7, 2.0)}), 8, "alpha 1.7 to 2 (train: 0.7 to 1.5)"),
        ("viscous_friction", _space({"friction_r.F_v": Uniform(6.0, 10.0), "friction_phi.F_v": Uniform(1.5, 2.5)}),
         8, "F_v 6 to 10 N s/m and 1.5 to 2.5 N m s (train: 0 to 4, 0 to 1)"),
        ("coulomb_friction", _space({"friction_r.F_c": Uniform(3.0, 5.0), "friction_phi.F_c": Uniform(1.2, 2.0)}),
         8, "F_c 3 to 5 N and 1.2 to 2 N m (train: 0 to 2, 0 to 0.8)"),
        ("sinusoidal_load", _space({
            "disturbance_r.d1": Uniform(2.0, 5.0), "disturbance_phi.d1": Uniform(1.0, 2.0),
            "disturbance_r.f_d": Uniform(0.5, 2.0), "disturbance_phi.f_d": Uniform(0.5, 2.0),
            "disturbance_r.p_d": Uniform(0.0, _TWO_PI), "disturbance_phi.p_d": Uniform(0.0, _TWO_PI),
        }), 8, "d1 2 to 5 N and 1 to 2 N m at 0.5 to 2 Hz (train: none)"),
    ]  # fmt: skip
    unseen = [
        ("clockwise", _space({"path.direction": -1}), 16, "the train circles, clockwise"),
        ("start_phase", _space({"path.phase": Uniform(math.pi / 4, 7 * math.pi / 4)}), 16,
         "the train circles from a start phase of pi/4 to 7 pi/4 (train: 0)"),
        ("large_fast", _space({"path.radius": Uniform(0.29, 0.32), "path.period": Uniform(1.6, 1.78),
                               "path.x_c": Uniform(0.55, 0.6)}), 8,
         "radius 0.29 to 0.32 m, period 1.6 to 1.78 s (train: 0.18 to 0.28 m, 1.8 to 2.4 s)"),
        ("small_slow", _space({"path.radius": Uniform(0.1, 0.17), "path.period": Uniform(2.5, 3.2)}), 8,
         "radius 0.1 to 0.17 m, period 2.5 to 3.2 s"),
        ("figure_eight", _space(path={"path.width": Uniform(0.06, 0.12), "path.height": Uniform(0.18, 0.25),
                                      "path.period": Uniform(2.0, 2.6)}, kind="figure_eight"), 8,
         "figure eights (train: circles only)"),
        ("ellipse", _space(path={"path.a_x": Uniform(0.12, 0.2), "path.a_y": Uniform(0.22, 0.3)}, kind="lissajous"),
         8, "ellipses a_x 0.12 to 0.2 m, a_y 0.22 to 0.3 m, period 2 s (train: circles only)"),
    ]  # fmt: skip
    sets = [
        DrawSet("validation", "validation", _seed(1), _components(_seed(1), [("train", TRAIN_SPACE, 64, "")]),
                "a fixed sample of train, for checkpoint selection"),
        DrawSet("interpolation", "test", _seed(2), _components(_seed(2), [("train", TRAIN_SPACE, 64, "")]),
                "new draws inside the train ranges"),
        DrawSet("extrapolation", "test", _seed(3), _components(_seed(3), extrap),
                "one feature group beyond its train range per draw, the others from train"),
        DrawSet("unseen_paths", "test", _seed(4), _components(_seed(4), unseen),
                "paths (direction, start phase, size and speed, shape) not in train; plants from train"),
        DrawSet("nominal", "benchmark", 0,
                (Component("nominal", ContextSpace({}), 1, 0, "the paper's task (SPEC 1 to 5)"),),
                "the paper's nominal benchmark task"),
        DrawSet("repeat", "repeat", _seed(5),
                _components(_seed(5), [("train_period_2s", _space({"path.period": 2.0}), 4, "train, period 2 s")]),
                "draws of train on which learning across repeated trials is scored (repeat track)"),
    ]
    return {s.name: s for s in sets}


#: Every finite set by name.
SETS: dict[str, DrawSet] = _build_sets()


def get_set(name: str) -> DrawSet:
    """The set ``name``; :class:`SosmcError` listing the valid names otherwise."""
    if name not in SETS:
        raise SosmcError(f"unknown suite-2.0 set {name!r}. Valid sets: {list(SETS)}")
    return SETS[name]


def get_track(name: str) -> tuple[str, ...]:
    """The sets of track ``name``; :class:`SosmcError` listing the valid names otherwise."""
    if name not in TRACKS:
        raise SosmcError(f"unknown suite-2.0 track {name!r}. Valid tracks: {list(TRACKS)}")
    return TRACKS[name]


def sample_train(n: int, seed: int) -> list[Context]:
    """``n`` contexts of the ``train`` distribution drawn with ``seed`` in ``0 .. 2**32 - 1``.

    Raises
    ------
    SosmcError
        For a seed of the held-out streams (``>= 2**32``) or a negative one.
    """
    if isinstance(seed, bool) or not isinstance(seed, int):
        raise TypeError(f"seed must be an int in 0 .. {RESERVED_SEED_BASE - 1}, got {seed!r}")
    if not 0 <= seed < RESERVED_SEED_BASE:
        raise SosmcError(f"train seeds are 0 .. {RESERVED_SEED_BASE - 1} (the held-out sets use the seeds from "
                         f"{RESERVED_SEED_BASE} on), got seed={seed}")  # fmt: skip
    return TRAIN_SPACE.sample(n, seed)


def distributions() -> dict[str, dict[str, Any]]:
    """The ``sets`` entry of a leaderboard report: ``train`` (no fixed draws) and every finite set."""
    train = {"n_draws": None, "seed": None, "version": SUITE2_VERSION, "role": "train",
             "description": f"the distribution agents may train on: sample_train(n, seed) with 0 <= seed < "
                            f"{RESERVED_SEED_BASE}", "ranges": {"train": TRAIN_SPACE.to_dict()["ranges"]},
             "components": []}  # fmt: skip
    return {"train": train, **{name: s.to_dict() for name, s in SETS.items()}}


def _check(sets: list[str]) -> None:  # pragma: no cover - the command-line check
    from .batch import run_controller_batch

    for name in sets:
        s = get_set(name)
        res = run_controller_batch("sosmc", {"gamma": 100.0}, [d.context for d in s.draws], [d.seed for d in s.draws])
        worst = max(range(len(res)), key=lambda i: math.inf if res[i]["rms"] is None else res[i]["rms"])
        r = res[worst]["rms"]
        fails = sum(1 for x in res if x["rms"] is None or x["rms"] > 1e-3)
        print(f"{name}: {s.n_draws} draws, SOSMC gamma=100 fails on {fails}; worst draw {worst} "
              f"({s.draws[worst].component}): {'diverged' if r is None else f'{r * 1e6:.1f} um'}")


__all__ = [
    "RESERVED_SEED_BASE",
    "SETS",
    "SUITE2_VERSION",
    "TEST_SETS",
    "TRACKS",
    "TRACK_DESCRIPTIONS",
    "TRAIN_SPACE",
    "Component",
    "Draw",
    "DrawSet",
    "distributions",
    "get_set",
    "get_track",
    "sample_train",
]

if __name__ == "__main__":  # pragma: no cover
    import sys

    _check([a for a in sys.argv[1:] if not a.startswith("-")] or [n for n in SETS if n != "validation"])
