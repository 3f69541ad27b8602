"""Suite 2.0 sets: sizes, seed streams, disjointness, what each test set holds out, and that the
reference policy (SOSMC gamma = 100) never fails on a held-out draw (SPEC section 8)."""

from __future__ import annotations

import hashlib

import pytest

from sosmc_gym.bench.suite2 import sets as s2
from sosmc_gym.bench.suite2.batch import run_controller_batch
from sosmc_gym.errors import SosmcError
from sosmc_gym.sim.context import Context

HELD_OUT = ("validation", *s2.TEST_SETS, "repeat")


def test_sizes_roles_and_tracks() -> None:
    for name in s2.TEST_SETS:
        assert s2.SETS[name].role == "test"
        assert s2.SETS[name].n_draws >= 64
    assert s2.SETS["validation"].n_draws >= 64
    assert [d.context for d in s2.SETS["nominal"].draws] == [Context()]
    assert list(s2.TRACKS) == ["generalization", "nominal", "repeat"]
    assert s2.TRACKS["generalization"] == s2.TEST_SETS


#: SHA-256 (first 16 hex digits) of each set's draws as JSON lines: suite 2.0 is versioned, so a change of
#: a range, a seed or a component must change SUITE2_VERSION and these digits together.
DIGESTS = {
    "validation": "19ab59eb6100df18",
    "interpolation": "d439bd0826350baa",
    "extrapolation": "36d43a8b04335416",
    "unseen_paths": "4158bcfb41670f2f",
    "nominal": "256a194688e0f123",
    "repeat": "934103f21359a825",
}


FAST_SETS = ("validation", "interpolation", "extrapolation", "nominal", "repeat")


def _check_digests(names: tuple[str, ...]) -> None:
    for name in names:
        text = "\n".join(d.context.to_json() for d in s2.SETS[name].draws)
        assert hashlib.sha256(text.encode()).hexdigest()[:16] == DIGESTS[name], name


@pytest.mark.slow
def test_unseen_paths_are_versioned_and_held_out() -> None:
    """(slow: building 16 figure-eight and ellipse contexts validates their paths densely, ~5 s)"""
    _check_digests(("unseen_paths",))
    for d in s2.SETS["unseen_paths"].draws:
        why = s2.TRAIN_SPACE.violations(d.context)
        assert why, d.name
        assert all(w.startswith("path.") for w in why), (d.name, why)
        assert (d.context.delay, d.context.Ts, d.context.u_max) == (0, 0.01, Context().u_max)
    _reference_never_fails(("unseen_paths",))


def test_draws_are_versioned_and_fixed_where_the_kernels_share() -> None:
    assert s2.SUITE2_VERSION == "2.0"
    _check_digests(FAST_SETS)
    assert [d.context for d in s2._build_sets()["repeat"].draws] == [d.context for d in s2.SETS["repeat"].draws]
    for name in FAST_SETS:
        for d in s2.SETS[name].draws:
            assert (d.context.delay, d.context.Ts, d.context.u_max) == (0, 0.01, Context().u_max)
            assert d.seed == d.index


def test_held_out_seeds_are_a_stream_train_never_uses() -> None:
    for name in HELD_OUT:
        assert all(c.seed >= s2.RESERVED_SEED_BASE for c in s2.SETS[name].components)
    with pytest.raises(SosmcError, match="held-out sets use the seeds"):
        s2.sample_train(4, s2.RESERVED_SEED_BASE)
    with pytest.raises(SosmcError, match="train seeds"):
        s2.sample_train(4, -1)
    with pytest.raises(TypeError, match="seed must be an int"):
        s2.sample_train(4, 1.0)  # type: ignore[arg-type]
    assert all(s2.TRAIN_SPACE.contains(c) for c in s2.sample_train(16, 123))


def test_sets_are_disjoint() -> None:
    seen: dict[str, str] = {}
    for name in FAST_SETS:
        for d in s2.SETS[name].draws:
            key = d.context.to_json()
            assert key not in seen, f"{d.name} equals a draw of {seen.get(key)}"
            seen[key] = name


def test_what_each_test_set_holds_out() -> None:
    """Interpolation and validation lie inside train; every extrapolation and unseen-path draw has a
    feature beyond it (extrapolation: plant or estimate, path from train; unseen paths: the path)."""
    for name in ("validation", "interpolation", "repeat"):
        assert all(s2.TRAIN_SPACE.contains(d.context) for d in s2.SETS[name].draws), name
    for d in s2.SETS["extrapolation"].draws:
        why = s2.TRAIN_SPACE.violations(d.context)
        assert why, d.name
        assert not any(w.startswith("path.") for w in why), (d.name, why)


def _reference_never_fails(names: tuple[str, ...]) -> None:
    draws = [d for name in names for d in s2.SETS[name].draws]
    res = run_controller_batch("sosmc", {"gamma": 100.0}, [d.context for d in draws], [d.seed for d in draws])
    bad = [(d.name, r["rms"]) for d, r in zip(draws, res, strict=True) if r["rms"] is None or r["rms"] > 1e-3]
    assert not bad


def test_reference_never_fails_on_a_held_out_draw() -> None:
    """SOSMC gamma = 100 neither diverges nor exceeds 1 mm on any draw of the held-out sets (unseen paths:
    in the slow test above)."""
    _reference_never_fails(("interpolation", "extrapolation", "repeat", "nominal"))


def test_unknown_names_list_the_valid_ones() -> None:
    with pytest.raises(SosmcError, match=r"unknown suite-2.0 set 'interp'. Valid sets: \['validation'"):
        s2.get_set("interp")
    with pytest.raises(SosmcError, match=r"Valid tracks: \['generalization', 'nominal', 'repeat'\]"):
        s2.get_track("general")


def test_distributions_document_every_set() -> None:
    d = s2.distributions()
    assert set(d) == {"train", *s2.SETS}
    for name, entry in d.items():
        assert {"n_draws", "seed", "ranges"} <= set(entry), name
    assert d["unseen_paths"]["n_draws"] == 64  # without building its draws
    assert d["extrapolation"]["ranges"]["heavy_payload"]["payload"] == {"type": "uniform", "lo": 6.0, "hi": 12.0}
