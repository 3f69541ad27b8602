"""The robustness atlas (issue 18): grid points are evaluate() runs, edges bracket the divergence, files, CLI."""

from __future__ import annotations

import csv
import json
import math

import numpy as np
import pytest

from sosmc_gym.bench.atlas import Axis, default_base, run_atlas
from sosmc_gym.bench.atlas.run import grid_contexts
from sosmc_gym.bench.atlas.spec import PolicySpec, resolve_feature
from sosmc_gym.cli import main
from sosmc_gym.controllers import make_controller
from sosmc_gym.envs.evaluation import evaluate
from sosmc_gym.errors import SosmcError
from sosmc_gym.sim.context import Context

BASE = default_base()
#: A small plane that crosses the gamma = 0 stability edge (near alpha 0.5).
X = Axis("alpha", 0.3, 1.0, 4, "log")
Y = Axis("tau_e", 2e-3, 6e-3, 2, "log")


@pytest.fixture(scope="module")
def atlas():
    return run_atlas(X, Y, ["sosmc:gamma=0", "kelly"], n_bisect=4)


def _evaluate(spec: PolicySpec, ctx: Context):
    kw = dict(spec.options)
    ctrl = make_controller(spec.name, theta_hat0=ctx.theta_hat0, u_max=ctx.u_max, **kw)
    return evaluate(ctrl, context=ctx)


def test_grid_points_are_evaluate_runs(atlas):
    m = atlas.maps[0]
    assert m.diverged.any()
    assert not m.diverged.all()  # the plane crosses the edge
    x, y = X.bind(BASE), Y.bind(BASE)
    contexts = grid_contexts(BASE, x, y, atlas.xs, atlas.ys)
    for mp in atlas.maps:
        for i, ctx in enumerate(contexts):
            iy, ix = divmod(i, len(atlas.xs))
            res = _evaluate(mp.policy, ctx)
            assert bool(mp.diverged[iy, ix]) == res.diverged
            if res.diverged:
                assert math.isnan(mp.rms_r[iy, ix])
                assert mp.divergence_time[iy, ix] == pytest.approx(res.divergence_time, abs=1e-12)
            else:
                assert mp.rms_r[iy, ix] == pytest.approx(res.rms_r, rel=1e-12)
                assert mp.rms_phi[iy, ix] == pytest.approx(res.rms_phi, rel=1e-12)


def test_edges_bracket_the_divergence_and_shrink_by_bisection(atlas):
    m = atlas.maps[0]
    assert len(m.edges) == len(atlas.ys)  # one edge per row: stable above, diverged below
    step = math.log(atlas.xs[1] / atlas.xs[0])
    for e in m.edges:
        ctx = BASE.replace(alpha=e.x_stable, **{"motor_r.tau_e": e.y, "motor_phi.tau_e": e.y})
        assert not _evaluate(m.policy, ctx).diverged
        ctx = BASE.replace(alpha=e.x_unstable, **{"motor_r.tau_e": e.y, "motor_phi.tau_e": e.y})
        assert _evaluate(m.policy, ctx).diverged
        assert e.n_bisections == 4
        assert abs(math.log(e.x_stable / e.x_unstable)) == pytest.approx(step / 2**4, rel=1e-9)
        assert e.unstable_side == "low"


def test_tau_e_means_both_motors_and_group_names_both_joints():
    assert resolve_feature("tau_e", BASE) == ("motor_r.tau_e", "motor_phi.tau_e")
    assert resolve_feature("friction.F_v", BASE) == ("friction_r.F_v", "friction_phi.F_v")
    assert resolve_feature("motor_r.tau_e", BASE) == ("motor_r.tau_e",)
    ctx = BASE.replace(**Axis("tau_e", 1e-3, 1e-2).bind(BASE).setting(5e-3))
    assert ctx.motor_r.tau_e == pytest.approx(5e-3)
    assert ctx.motor_phi.tau_e == pytest.approx(5e-3)


@pytest.mark.parametrize(
    ("name", "message"),
    [("tau", "unknown atlas feature 'tau'"), ("motor.tau", "unknown atlas feature 'motor.tau'"),
     ("path.kind", "cannot be an atlas axis"), ("path.direction", "cannot be an atlas axis")],
)  # fmt: skip
def test_bad_features_are_refused_naming_the_valid_ones(name, message):
    with pytest.raises(SosmcError, match=message):
        resolve_feature(name, BASE)


def test_integer_axis_takes_the_distinct_integers():
    ax = Axis("delay", 0, 3, 64).bind(BASE)
    assert ax.integer
    np.testing.assert_array_equal(ax.values(), [0, 1, 2, 3])
    assert BASE.replace(**ax.setting(2.0)).delay == 2


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [({"lo": 1.0, "hi": 1.0}, "lo < hi"), ({"lo": 0.0, "hi": 1.0, "scale": "log"}, "log scale needs lo > 0"),
     ({"lo": 0.1, "hi": 1.0, "n": 1}, "n must be"), ({"lo": 0.1, "hi": 1.0, "scale": "cubic"}, "unknown scale"),
     ({"lo": float("nan"), "hi": 1.0}, "finite")],
)  # fmt: skip
def test_bad_axes_are_refused(kwargs, message):
    with pytest.raises(SosmcError, match=message):
        Axis("alpha", **kwargs)


def test_policy_specs():
    assert PolicySpec.parse("sosmc_modified:gamma=100").label == "sosmc_modified gamma=100"
    with pytest.raises(SosmcError, match="Unknown controller 'sosmcc'"):
        PolicySpec.parse("sosmcc")
    with pytest.raises(SosmcError, match="unknown option"):
        PolicySpec.parse("sosmc:alpha=2")
    with pytest.raises(SosmcError, match="gamma does not apply"):
        PolicySpec.parse("pd:gamma=1")
    with pytest.raises(SosmcError, match=">= 0"):
        PolicySpec.parse("sosmc:gamma=-1")


def test_same_feature_twice_and_invalid_points_are_refused():
    with pytest.raises(SosmcError, match="both set"):
        run_atlas(Axis("tau_e", 1e-3, 2e-3, 2), Axis("motor_r.tau_e", 1e-3, 2e-3, 2), ["sosmc"])
    with pytest.raises(SosmcError, match="is not a valid context"):
        run_atlas(Axis("theta3", -5.0, 1.0, 2), Axis("alpha", 0.5, 1.0, 2), ["sosmc"])


def test_files(tmp_path, atlas):
    out = tmp_path / "atlas"
    paths = atlas.write(out, figure=True)
    assert sorted(p.name for p in paths) == ["atlas.csv", "atlas.json", "atlas.png", "boundary.csv"]
    assert sorted(p.name for p in out.iterdir()) == ["atlas.csv", "atlas.json", "atlas.png", "boundary.csv"]
    with open(out / "atlas.csv", encoding="utf-8") as fh:
        rows = list(csv.DictReader(fh))
    assert len(rows) == 2 * len(atlas.xs) * len(atlas.ys)
    div = [r for r in rows if r["diverged"] == "true"]
    assert div
    assert all(r["rms"] == "" for r in div)  # a diverged point is never a number
    first = rows[0]
    assert float(first["x"]) == atlas.xs[0]
    meta = json.loads((out / "atlas.json").read_text())
    assert Context.from_dict(meta["base_context"]) == BASE
    assert meta["y"]["sets"] == ["motor_r.tau_e", "motor_phi.tau_e"]
    assert [p["label"] for p in meta["policies"]] == ["sosmc gamma=0", "kelly"]
    with open(out / "boundary.csv", encoding="utf-8") as fh:
        edges = list(csv.DictReader(fh))
    assert len(edges) == len(atlas.boundary_rows())
    assert (out / "atlas.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    with pytest.raises(SosmcError, match="not empty"):
        atlas.write(out)  # a result is never overwritten without force
    atlas.write(out, force=True, figure=False)


def test_cli_runs_and_writes(tmp_path, capsys):
    out = tmp_path / "a"
    argv = ["atlas", "--x", "alpha", "--x-range", "0.4", "1", "--nx", "2", "--ny", "2", "--policy", "sosmc:gamma=0",
            "--bisect", "1", "--no-figure", "--no-progress", "--out", str(out)]  # fmt: skip
    assert main(argv) == 0
    text = capsys.readouterr().out
    assert "sosmc gamma=0: stable on" in text
    assert sorted(p.name for p in out.iterdir()) == ["atlas.csv", "atlas.json", "boundary.csv"]


@pytest.mark.parametrize(
    ("argv", "message"),
    [(["--x", "tau"], "unknown atlas feature 'tau'"), (["--x", "payload"], "give its range with --x-range"),
     (["--policy", "sosmcc"], "Unknown controller 'sosmcc'"), (["--nx", "1"], "--nx"),
     (["--x-scale", "cubic"], "invalid choice")],
)  # fmt: skip
def test_cli_errors_are_one_line_exit_2(tmp_path, capsys, argv, message):
    assert main(["atlas", *argv, "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1
    assert message in err
    assert not (tmp_path / "o").exists()


def test_cli_refuses_a_result_before_running_and_replaces_a_partial_set(tmp_path, capsys, monkeypatch):
    import sosmc_gym.bench.atlas as atlas_mod

    out = tmp_path / "o"
    out.mkdir()
    (out / "atlas.csv").write_text("a previous result")
    calls = []
    monkeypatch.setattr(atlas_mod, "run_atlas", lambda *a, **k: calls.append(1))
    argv = ["atlas", "--nx", "2", "--ny", "2", "--no-figure", "--no-progress", "--out", str(out)]
    assert main(argv) == 2
    assert "not empty" in capsys.readouterr().err
    assert calls == []  # nothing ran
    assert (out / "atlas.csv").read_text() == "a previous result"
    (out / ".incomplete").write_text('{"files": ["atlas.csv"]}')  # the partial set of a run that died
    monkeypatch.undo()
    assert main([*argv, "--bisect", "0", "-p", "pd"]) == 0
    assert sorted(p.name for p in out.iterdir()) == ["atlas.csv", "atlas.json", "boundary.csv"]
