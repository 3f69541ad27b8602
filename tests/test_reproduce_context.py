"""The reproduction around a base context (issue 13): default bit for bit, other bases honoured, CLI --context."""

from __future__ import annotations

import json
import re

import pytest

from sosmc_gym.bench.reproduce import CONTEXT_FILE, load_context, reproduce
from sosmc_gym.bench.reproduce.experiments import (
    GRIDS,
    NOMINAL_PLANT,
    PAPER_CONTEXT,
    U_MAX_OFF,
    Grid,
    RunSpec,
    check_base,
    edge_tasks,
    make_reference_controller,
    plan,
    simulate,
    simulate_batch,
    simulate_many,
)
from sosmc_gym.cli import main
from sosmc_gym.errors import SosmcError
from sosmc_gym.sim.context import Context, CustomPath
from sosmc_gym.sim.trajectories import Circle

#: A grid small enough for a whole reproduction in a few seconds (coarse bisections).
TINY = Grid(name="tiny", alphas=(0.3, 1.0), tau_es=(2.5e-3, 30e-3), tau_ms=(8.816e-3,), horizon_alphas=(1.0,),
            gammas=(0.0, 100.0), fig5_gammas=(0.0,), alpha_tol=0.2, tau_rel_tol=0.5)  # fmt: skip

DELAY1 = PAPER_CONTEXT.replace(delay=1)


# ---------------------------------------------------------------------------
# the default base is today's reproduction
def test_default_base_is_the_legacy_task():
    assert Context(u_max=U_MAX_OFF) == PAPER_CONTEXT
    assert RunSpec().base == PAPER_CONTEXT
    legacy = {"n_revolutions": 2, "u_max": U_MAX_OFF}
    assert RunSpec().context() == Context.from_env_kwargs(plant=NOMINAL_PLANT, **legacy)
    assert RunSpec(tau_e=5e-3).context() == Context.from_env_kwargs(plant=NOMINAL_PLANT.with_tau_e(5e-3), **legacy)
    assert RunSpec(tau_m=1e-3).context() == Context.from_env_kwargs(plant=NOMINAL_PLANT.with_tau_m(1e-3), **legacy)
    assert RunSpec(alpha=None) == RunSpec(alpha=1.0)  # the base's estimate is alpha = 1: one key
    assert plan(GRIDS["quick"], 3) == plan(GRIDS["quick"], 3, PAPER_CONTEXT)
    # no extra grid point for the default base (the grid's nominal tau_m is rounded to 12 decimals)
    assert len(plan(GRIDS["paper"], 0)["fig4"]) == len(GRIDS["paper"].gammas) * len(GRIDS["paper"].tau_ms)


#: Rows of ``sosmc-gym reproduce --workers 1`` before contexts (the CSV cells, repr of the floats): grid rows
#: (batched env) and bisection rows (scalar env through evaluate).
GOLDEN_GRID = [
    (RunSpec("sosmc", 100.0, 1.0), "4.082549116974926e-05", "5.865015592271037e-05", None),
    (RunSpec("sosmc", 0.0, 1.0), "8.446414300983725e-05", "0.0001897115854591065", None),
    (RunSpec("sosmc", 0.0, 0.3), None, None, "1.08"),
    (RunSpec("sosmc", 10.0, 1.0, tau_e=0.03), None, None, "1.98"),
]
GOLDEN_BISECTION = [
    (RunSpec("sosmc", 0.0, 1.0, tau_e=0.030495901363953814), "0.001441847910991662", "0.0011650100910721617", None),
    (RunSpec("sosmc", 0.0, 1.0, tau_e=0.0307469176062019), "0.004532831356917969", "0.001788977135467796", None),
    (RunSpec("sosmc", 0.0, 0.5175000000000001), None, None, "2.79"),
]


#: Relative tolerance of those raw floats on another CPU: numpy's SIMD ``sin``/``cos``/``arctan2`` of the path
#: differ in the last bit between CPUs (AVX-512, AVX2, none), which moved raw metrics by at most 6.9e-12
#: (benchmarks/numpy_reproducibility.out.txt); on the recording machine they are equal bit for bit.
CROSS_CPU_RTOL = 1e-9


@pytest.mark.parametrize(("batched", "golden"), [(True, GOLDEN_GRID), (False, GOLDEN_BISECTION)])
def test_default_base_reproduces_the_old_numbers_to_the_cross_cpu_digits(batched, golden):
    rows = simulate_many([g[0] for g in golden], batched=batched)
    for (spec, rms_r, rms_phi, t_div), row in zip(golden, rows, strict=True):
        for key, want in (("rms_r", rms_r), ("rms_phi", rms_phi)):
            if want is None:
                assert row[key] is None, (spec, key)
            else:
                assert row[key] == pytest.approx(float(want), rel=CROSS_CPU_RTOL, abs=0.0), (spec, key)
        got_div = None if row["divergence_time"] is None else repr(row["divergence_time"])
        assert got_div == t_div, spec
        assert repr(row["tau_e"]) == ("0.0025" if spec.tau_e is None else repr(spec.tau_e))
        assert repr(row["tau_m"]) == "0.008816326530612243"


# ---------------------------------------------------------------------------
# another base is honoured
def test_a_delay_of_one_sample_raises_the_sosmc_rms_as_spec_8_says():
    nominal = simulate(RunSpec("sosmc", 100.0, 1.0))
    spec = RunSpec("sosmc", 100.0, 1.0, base=DELAY1)
    assert spec.context().delay == 1
    row = simulate(spec)
    assert not row["diverged"]
    for key in ("rms_r", "rms_phi"):  # SPEC section 8: about 5.5 mm in both DOF (70 um without the delay)
        assert 3e-3 < row[key] < 8e-3, (key, row[key])
        assert row[key] > 50 * nominal[key]
    (batched,) = simulate_batch([spec])  # the batched env honours the delay too
    assert batched["rms_r"] == pytest.approx(row["rms_r"], rel=1e-9)
    assert batched["rms_phi"] == pytest.approx(row["rms_phi"], rel=1e-9)


def test_friction_and_u_max_of_the_base_are_honoured():
    nominal = simulate(RunSpec("sosmc", 100.0, 1.0))
    viscous = PAPER_CONTEXT.replace(**{"friction_r.F_v": 20.0, "friction_phi.F_v": 5.0})
    rows = simulate_many([RunSpec("sosmc", 100.0, 1.0, base=viscous)])
    ratio = rows[0]["rms_r"] / nominal["rms_r"]
    assert 3.0 < ratio < 20.0  # SPEC section 8: about 8x
    limited = PAPER_CONTEXT.replace(**{"u_max.r": 50.0, "u_max.phi": 200.0})  # below the first samples' peaks
    row = simulate(RunSpec("sosmc", 100.0, 1.0, base=limited))
    assert row["peak_u_r"] <= 50.0
    assert row["peak_u_phi"] <= 200.0
    assert nominal["peak_u_r"] > 80.0  # the limit binds: the result is not the limit-off one
    assert row["rms_r"] != nominal["rms_r"]


def test_batched_rows_equal_scalar_runs_on_a_noisy_delayed_base():
    noisy = DELAY1.replace(**{"sensor_r.noise_q": 1e-5, "sensor_phi.noise_q": 1e-5, "sensor_r.quantization": 1e-5})
    specs = [RunSpec("sosmc", g, a, base=noisy) for g in (10.0, 100.0) for a in (0.8, 1.0)]
    for spec, row in zip(specs, simulate_batch(specs), strict=True):  # each row's noise as the scalar env's
        one = simulate(spec)
        assert row["rms_r"] == pytest.approx(one["rms_r"], rel=1e-9), spec
        assert row["rms_phi"] == pytest.approx(one["rms_phi"], rel=1e-9), spec


def test_the_base_theta_hat0_is_the_estimate_where_the_run_sets_no_alpha():
    base = PAPER_CONTEXT.replace(**{"theta_hat0.theta3": 10.0})  # wrong in one component only
    spec = RunSpec("sosmc", 0.0, None, base=base)
    assert spec.alpha is None
    ctx = spec.context()
    assert ctx.theta_hat0 == (15.0, 5.0, 10.0)
    assert make_reference_controller(spec, ctx).theta_hat0 == (15.0, 5.0, 10.0)  # the controller got it
    rows = simulate_many([spec, RunSpec("sosmc", 0.0, 1.0, base=base), RunSpec("sosmc", 0.0, 1.0)])
    assert rows[0]["alpha"] is None
    assert rows[0]["rms_phi"] != rows[2]["rms_phi"]  # theta3 matters for phi
    assert rows[1]["rms_phi"] == rows[2]["rms_phi"]  # alpha = 1 set by the run: the nominal estimate again
    p = plan(TINY, 0, base)
    assert {s.alpha for s in p["fig3"] + p["fig4"]} == {None}
    assert {s.alpha for s in p["fig2"]} == set(TINY.alphas)
    assert all(s.context().theta_hat0 == (15.0, 5.0, 10.0) for s in p["fig3"])


def test_plan_and_edges_center_on_the_base():
    base = PAPER_CONTEXT.replace(**{"motor_r.tau_e": 5e-3, "motor_phi.tau_e": 5e-3}).with_alpha(0.8)
    p = plan(TINY, 0, base)
    assert sorted({s.value("tau_e") for s in p["fig3"]}) == pytest.approx([2.5e-3, 5e-3, 30e-3])
    assert sorted({s.alpha for s in p["fig2"]}) == [0.3, 0.8, 1.0]
    assert all(s.base == base for f in p.values() for s in f)
    rows = {"fig3": [{"controller": "sosmc", "gamma": 0.0, "tau_e": t, "diverged": t > 0.02}
                     for t in (2.5e-3, 5e-3, 30e-3)]}  # fmt: skip
    (task,) = [t for t in edge_tasks(TINY, rows, base) if t.figure == "fig3"]
    assert (task.x_stable, task.x_unstable) == (5e-3, 30e-3)
    assert task.base.base == base
    assert task.base.alpha == pytest.approx(0.8)


def test_bad_bases_and_batches_are_refused():
    with pytest.raises(TypeError, match=r"must be a sosmc_gym\.sim\.context\.Context"):
        RunSpec(base=NOMINAL_PLANT)
    with pytest.raises(SosmcError, match="cannot be stored as JSON"):
        check_base(Context(path=CustomPath(Circle())))
    with pytest.raises(SosmcError, match="one common base context"):
        simulate_batch([RunSpec(), RunSpec(base=DELAY1)])
    rows = simulate_many([RunSpec("sosmc", 100.0, 1.0), RunSpec("sosmc", 100.0, 1.0, base=DELAY1)])
    assert rows[0]["rms_r"] < 1e-4 < rows[1]["rms_r"]  # grouped by base, each batch with its own


# ---------------------------------------------------------------------------
# the reproduction and its command line
def test_reproduce_around_a_base_records_it(tmp_path):
    rep = reproduce(tmp_path / "d", grid=TINY, revolutions=0, workers=1, progress=False, make_figures=False,
                    context=DELAY1)  # fmt: skip
    assert Context.from_json((tmp_path / "d" / CONTEXT_FILE).read_text()) == DELAY1
    assert load_context(tmp_path / "d") == DELAY1
    meta = json.loads((tmp_path / "d" / "claims.json").read_text())["meta"]
    assert Context.from_dict(meta["context"]) == DELAY1
    assert "delay = 1" in (tmp_path / "d" / "report.md").read_text()
    row = next(r for r in rep.tables["fig2"] if r["gamma"] == 100.0 and r["alpha"] == 1.0)
    assert 3e-3 < row["rms_r"] < 8e-3
    with pytest.raises(SosmcError, match="cannot be stored as JSON"):
        reproduce(tmp_path / "e", grid=TINY, context=Context(path=CustomPath(Circle())))
    assert not (tmp_path / "e").exists()


def test_cli_context_file(tmp_path, monkeypatch, capsys):
    monkeypatch.setitem(GRIDS, "tiny", TINY)
    good = tmp_path / "delay1.json"
    good.write_text(DELAY1.to_json())
    out = tmp_path / "out"
    argv = ["reproduce", "--grid", "tiny", "--revolutions", "0", "--workers", "1", "--no-progress", "--no-figures"]
    assert main([*argv, "--out", str(out), "--context", str(good)]) == 0
    assert Context.from_json((out / CONTEXT_FILE).read_text()) == DELAY1
    capsys.readouterr()
    bad_value = json.loads(DELAY1.to_json())
    bad_value["delay"] = -1
    unknown = json.loads(DELAY1.to_json())
    unknown["friction_r.Fv"] = 1.0
    cases = {
        "missing.json": (None, "no such file"),
        "broken.json": ("{not json", "not a valid context JSON document"),
        "negative.json": (json.dumps(bad_value), r"delay must be in 0\.\.399"),
        "unknown.json": (json.dumps(unknown), "unknown context feature 'friction_r.Fv'"),
        "binary.json": (b"\xff\xfe\x00", "not UTF-8"),
    }
    for name, (content, message) in cases.items():
        path = tmp_path / name
        if isinstance(content, bytes):
            path.write_bytes(content)
        elif content is not None:
            path.write_text(content)
        target = tmp_path / f"out_{name}"
        assert main([*argv, "--out", str(target), "--context", str(path)]) == 2, name
        err = capsys.readouterr().err
        assert len(err.strip().splitlines()) == 1, err
        assert "--context" in err, err
        assert name in err, err
        assert re.search(message, err), err
        assert not target.exists()
