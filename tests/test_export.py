"""Episode export (issue 18): every format round-trips bit for bit; the series are the episode's; files are claimed."""

from __future__ import annotations

import json
import sys

import numpy as np
import pytest

from sosmc_gym.bench.export import (
    EXPORT_FORMATS,
    SERIES,
    Episode,
    episode_from_result,
    load_episode,
    record_episode,
    save_episode,
)
from sosmc_gym.cli import main
from sosmc_gym.controllers import AdaptiveSOSMC, ComputedTorquePD, Kelly
from sosmc_gym.envs.env import RTRobotEnv
from sosmc_gym.envs.evaluation import evaluate
from sosmc_gym.errors import SosmcError
from sosmc_gym.sim.context import Context

#: A short task (a quarter revolution: 50 samples) with model error, so that theta_hat moves.
CTX = Context.from_alpha(0.8, n_revolutions=0.25)


@pytest.fixture(scope="module")
def episode() -> Episode:
    return record_episode(AdaptiveSOSMC(gamma=100.0, theta_hat0=CTX.theta_hat0), CTX)


@pytest.mark.parametrize("suffix", list(EXPORT_FORMATS))
def test_every_format_round_trips_bit_for_bit(tmp_path, episode, suffix):
    if suffix == ".parquet":
        pytest.importorskip("pyarrow")
    path = save_episode(episode, tmp_path / f"ep{suffix}")
    back = load_episode(path)
    assert list(back.series) == list(episode.series)
    for name, arr in episode.series.items():
        assert back.series[name].dtype == arr.dtype, name
        assert back.series[name].shape == arr.shape, name
        np.testing.assert_array_equal(back.series[name], arr, err_msg=name)  # NaN == NaN here
    assert back.context == episode.context
    assert Context.from_dict(back.context) == CTX
    assert back.controller == episode.controller
    assert back.summary == episode.summary
    assert back.provenance == episode.provenance


def test_series_are_the_episode_on_the_sample_grid(episode):
    ctrl = AdaptiveSOSMC(gamma=100.0, theta_hat0=CTX.theta_hat0)
    env = RTRobotEnv(context=CTX)
    res = evaluate(ctrl, env=env)
    s = episode.series
    K = CTX.n_steps
    assert all(a.shape[0] == K + 1 for a in s.values())
    np.testing.assert_array_equal(s["t"][:, 0], res.series["t"])
    np.testing.assert_array_equal(s["k"][:, 0], np.arange(K + 1))
    for name in ("q", "q_dot", "q_d", "q_dot_d", "f", "err"):
        np.testing.assert_array_equal(s[name], res.series[name], err_msg=name)
    np.testing.assert_array_equal(s["q_ddot_d"], env.reference_table[:, 4:6])
    np.testing.assert_array_equal(s["u"][:K], res.series["u"])
    assert np.isnan(s["u"][K]).all()
    assert np.isnan(s["s_dot"][K]).all()
    np.testing.assert_array_equal(s["theta_hat"][0], CTX.theta_hat0)
    np.testing.assert_array_equal(s["s"][0], [0.0, 0.0])
    assert not np.allclose(s["theta_hat"][-1], CTX.theta_hat0)  # the estimate adapted
    # the forward-Euler states: s_{k+1} = s_k + Ts s_dot_k
    np.testing.assert_allclose(s["s"][1:], s["s"][:-1] + CTX.Ts * s["s_dot"][:-1], rtol=1e-12, atol=1e-15)
    assert episode.summary["rms_r"] == res.rms_r
    assert episode.controller["controller"] == "sosmc"
    assert episode.controller["gamma"] == 100.0


def test_controller_signals_follow_the_controller():
    kelly = record_episode(Kelly(gamma=10.0), CTX)
    assert "v" in kelly.series
    assert "s" not in kelly.series
    assert "theta_hat" in kelly.series
    pd = record_episode(ComputedTorquePD(), CTX)
    assert "s" not in pd.series
    assert "v" not in pd.series
    plain = record_episode(lambda obs: np.zeros(2, dtype=np.float32), CTX)  # any policy: plant series only
    assert set(plain.series) == {"t", "k", "q", "q_dot", "q_d", "q_dot_d", "q_ddot_d", "u", "f", "err"}


def test_mat_file_has_named_fields_for_matlab(tmp_path, episode):
    import scipy.io

    path = save_episode(episode, tmp_path / "ep.mat")
    d = scipy.io.loadmat(path)
    K1 = episode.n_samples
    assert d["t"].shape == (K1, 1)
    assert d["q"].shape == (K1, 2)
    assert d["theta_hat"].shape == (K1, 3)
    for name in ("q_dot", "q_d", "q_dot_d", "q_ddot_d", "u", "f", "s", "s_dot"):
        assert d[name].shape == (K1, len(SERIES[name][0])), name
    ctx = json.loads(str(d["context_json"][0]))
    assert Context.from_dict(ctx) == CTX
    assert "machine" in json.loads(str(d["provenance_json"][0]))


def test_csv_reads_in_pandas_with_comment_lines(tmp_path, episode):
    pd = pytest.importorskip("pandas")
    path = save_episode(episode, tmp_path / "ep.csv")
    df = pd.read_csv(path, comment="#")
    assert list(df.columns[:4]) == ["t", "k", "r", "phi"]
    assert len(df) == episode.n_samples
    np.testing.assert_array_equal(df["theta_hat_1"].to_numpy(), episode.series["theta_hat"][:, 0])


def test_tracking_result_needs_its_context(tmp_path):
    res = evaluate(AdaptiveSOSMC(gamma=0.0), context=CTX)
    with pytest.raises(SosmcError, match="needs context="):
        save_episode(res, tmp_path / "a.npz")
    path = save_episode(res, tmp_path / "a.npz", context=CTX, controller={"name": "mine"})
    back = load_episode(path)
    assert back.controller == {"name": "mine"}
    assert "theta_hat" not in back.series
    with pytest.raises(TypeError, match="Episode or a TrackingResult"):
        save_episode({"t": [0.0]}, tmp_path / "b.npz")
    with pytest.raises(SosmcError, match="shape"):
        episode_from_result(res, CTX, internals={"theta_hat": np.zeros((3, 3))})


@pytest.mark.parametrize("name", ["ep.xlsx", "ep", "ep.MAT.txt"])
def test_unknown_suffix_is_a_clear_error(tmp_path, episode, name):
    with pytest.raises(SosmcError, match=r"unknown export format .*\['.mat', '.npz', '.csv', '.parquet'\]"):
        save_episode(episode, tmp_path / name)
    assert list(tmp_path.iterdir()) == []


def test_existing_file_is_never_overwritten_silently(tmp_path, episode):
    target = tmp_path / "ep.npz"
    target.write_bytes(b"another run's result")
    with pytest.raises(SosmcError, match="exists"):
        save_episode(episode, target)
    assert target.read_bytes() == b"another run's result"
    save_episode(episode, target, force=True)
    np.testing.assert_array_equal(load_episode(target).series["q"], episode.series["q"])
    assert sorted(p.name for p in tmp_path.iterdir()) == ["ep.npz"]  # no temporary file left


def test_claim_is_exclusive_when_the_name_appears_during_the_write(tmp_path, episode, monkeypatch):
    # another writer creates the file between our check and our link: the link refuses, their file stays
    import sosmc_gym.bench.export as ex

    target = tmp_path / "ep.csv"
    real = ex.encode_episode

    def encode_and_race(ep, suffix):
        data = real(ep, suffix)
        target.write_text("theirs")
        return data

    monkeypatch.setattr(ex, "encode_episode", encode_and_race)
    with pytest.raises(SosmcError, match="exists"):
        save_episode(episode, target)
    assert target.read_text() == "theirs"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["ep.csv"]


def test_evaluate_save_cli(tmp_path, capsys):
    out = tmp_path / "run.mat"
    argv = ["evaluate", "-c", "sosmc", "--alpha", "0.8", "--revolutions", "0.25"]
    assert main([*argv, "--save", str(out), "--json"]) == 0
    rows = json.loads(capsys.readouterr().out)
    ep = load_episode(out)
    assert rows[0]["saved"] == str(out)
    assert ep.summary["rms_r"] == rows[0]["rms_r"]
    assert ep.controller["controller"] == "sosmc"
    assert Context.from_dict(ep.context).alpha == pytest.approx(0.8, rel=1e-12)
    np.testing.assert_array_equal(ep.series["theta_hat"][0], Context.from_alpha(0.8).theta_hat0)
    # the same numbers as without --save
    assert main([*argv, "--json"]) == 0
    plain = json.loads(capsys.readouterr().out)
    assert plain[0]["rms_r"] == rows[0]["rms_r"]
    assert plain[0]["rms_phi"] == rows[0]["rms_phi"]


def test_evaluate_save_several_policies_one_file_each(tmp_path, capsys):
    assert main(["evaluate", "-c", "sosmc", "-c", "kelly", "--revolutions", "0.25", "--save",
                 str(tmp_path / "run.csv")]) == 0  # fmt: skip
    capsys.readouterr()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["run-kelly.csv", "run-sosmc.csv"]


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["--save", "{d}/run.xls"], "unknown export format '.xls'"),
        (["--save", "{d}/taken.csv"], "exists"),
        (["--force"], "--force applies to --save only"),
    ],
)
def test_evaluate_save_errors_exit_2_before_running(tmp_path, capsys, argv, message):
    (tmp_path / "taken.csv").write_text("x")
    argv = [a.format(d=tmp_path) for a in argv]
    assert main(["evaluate", "-c", "sosmc", *argv]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1
    assert message in err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["taken.csv"]


def test_parquet_without_pyarrow_names_the_extra(tmp_path, capsys, monkeypatch):
    monkeypatch.setitem(sys.modules, "pyarrow", None)  # import pyarrow raises ImportError
    assert main(["evaluate", "-c", "sosmc", "--save", str(tmp_path / "run.parquet")]) == 3
    assert "sosmc-gym[parquet]" in capsys.readouterr().err
    assert list(tmp_path.iterdir()) == []


def test_reproduction_exports_its_runs(tmp_path):
    from sosmc_gym.bench.reproduce.experiments import RunSpec, export_run, simulate

    spec = RunSpec(gamma=100.0, alpha=0.7, tau_e=5e-3)
    row = simulate(spec)
    ep = load_episode(export_run(spec, tmp_path / "run.npz"))
    assert ep.summary["rms_r"] == row["rms_r"]
    assert Context.from_dict(ep.context) == spec.context()
    np.testing.assert_array_equal(ep.series["theta_hat"][0], spec.context().theta_hat0)
    from_row = load_episode(export_run(row, tmp_path / "row.csv"))  # a CSV row of the reproduction
    np.testing.assert_array_equal(from_row.series["q"], ep.series["q"])
    with pytest.raises(SosmcError, match="exists"):
        export_run(spec, tmp_path / "run.npz")


@pytest.mark.slow
def test_sweep_exports_a_trial_model(tmp_path):
    from sosmc_gym.bench.leaderboard.policies import PolicySpec
    from sosmc_gym.bench.sweep.trial import TRIAL_LABEL, evaluate_on_context, export_trial_episode
    from sosmc_gym.policies.agents import PRETRAINED_DIR

    model = PRETRAINED_DIR / "ppo_residual_sosmc_suite2_turning.zip"
    ctx = Context(n_revolutions=1.0)
    ep = load_episode(export_trial_episode(model, tmp_path / "trial.mat", ctx))
    scored = evaluate_on_context(PolicySpec(TRIAL_LABEL, "agent", str(model)), ctx)
    assert ep.summary["rms_r"] == scored["rms_r_context"]
    assert ep.controller["agent"] == "ppo_residual_sosmc_suite2_turning"
    assert Context.from_dict(ep.context) == ctx
