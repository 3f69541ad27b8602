"""``sosmc-gym export`` and its runtime (issue 34): the folder, the numpy laws, the runtime without torch, parity.

The reference-controller tests need neither torch nor onnx. The agent tests need the ``rl`` and ``deploy`` extras
(``pytest.importorskip``). Parity compares the exported network (onnxruntime) with the torch policy on the same
machine, at the issue's 1e-5 on actions; nothing is compared with numbers recorded elsewhere.
"""

from __future__ import annotations

import ast
import copy
import csv
import json
import math
import subprocess
import sys
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

from sosmc_gym.deploy.export import export_policy, reference_vectors
from sosmc_gym.deploy.reference import ReferenceLaw
from sosmc_gym.errors import SosmcError

ROOT = Path(__file__).resolve().parent.parent
DEPLOY = ROOT / "sosmc_gym" / "deploy"
TURNING = "ppo_residual_sosmc_suite2_turning"
SHIPPED = ("ppo_residual_sosmc_suite2_turning", "ppo_residual_sosmc_suite2_turning_wide",
           "recurrent_ppo_residual_sosmc_suite2_inv")  # fmt: skip
#: The issue's parity of actions between the exported and the torch policy (same machine).
ACTION_TOL = 1e-5


def _loadmat(path: Path) -> dict:
    from scipy.io import loadmat

    return loadmat(path)


# ---------------------------------------------------------------------------
# reference controllers: JSON, vectors, the plain-numpy step


@pytest.mark.parametrize("law", ["sosmc", "sosmc_modified", "kelly", "pd"])
def test_numpy_law_equals_the_kernel_on_the_reference_vectors(tmp_path, law):
    out = export_policy(law, tmp_path / law)
    doc = json.loads((out / "controller.json").read_text())
    assert doc["law"] == law
    ref = _loadmat(out / "reference.mat")
    assert ref["obs"].shape == (400, 14)
    assert ref["u"].shape == (400, 2)
    numpy_law = ReferenceLaw.from_dict(doc)
    numpy_law.reset()
    for k in range(400):
        u = numpy_law.step(ref["obs"][k])
        np.testing.assert_allclose(u, ref["u"][k], rtol=0, atol=1e-12 * max(1.0, np.abs(ref["u"][k]).max()))
        np.testing.assert_allclose(numpy_law.theta_hat, ref["theta_hat"][k], rtol=0, atol=1e-12)
        if law in ("sosmc", "sosmc_modified"):
            np.testing.assert_allclose(numpy_law.s, ref["s"][k], rtol=0, atol=1e-12)
            np.testing.assert_allclose(numpy_law.s_dot, ref["s_dot"][k], rtol=0, atol=1e-12)
        elif law == "kelly":
            np.testing.assert_allclose(numpy_law.z, ref["s"][k], rtol=0, atol=1e-12)  # w
            np.testing.assert_allclose(numpy_law.s_dot, ref["s_dot"][k], rtol=0, atol=1e-12)  # v
    # the adaptive laws adapt on these vectors (a test of the estimate, not only of u)
    if law != "pd":
        assert np.abs(ref["theta_hat"][-1] - ref["theta_hat"][0]).max() > 1e-6


def test_reference_vectors_are_the_controllers_own_and_the_csv_holds_the_mat(tmp_path):
    from sosmc_gym.controllers import AdaptiveSOSMC

    out = export_policy("sosmc", tmp_path / "e")
    ref = _loadmat(out / "reference.mat")
    again = reference_vectors(AdaptiveSOSMC(gamma=100.0, alpha=1.0))
    for key in ("obs", "u", "s", "s_dot", "theta_hat"):
        np.testing.assert_array_equal(ref[key], again[key])
    with (out / "reference.csv").open() as fh:
        rows = list(csv.reader(fh))
    head = rows[0]
    assert head[:2] == ["r", "phi"]
    assert "u_F" in head
    assert "theta_hat3" in head
    table = np.array(rows[1:], dtype=np.float64)
    assert table.shape == (400, 14 + 2 + 2 + 2 + 3)
    np.testing.assert_array_equal(table[:, :14], ref["obs"])  # repr precision: exact
    np.testing.assert_array_equal(table[:, head.index("u_F") : head.index("u_F") + 2], ref["u"])
    # the gains of controller.json are Table 1's, the estimate alpha * nominal
    doc = json.loads((out / "controller.json").read_text())
    assert doc["K_p"] == [225.0, 225.0]
    assert doc["Lambda"] == [1.0, 5.0]
    assert doc["Gamma"] == [1000.0, 100.0, 100.0]
    assert doc["theta_hat0"] == [15.0, 5.0, 25.0 / 3.0]
    assert doc["Ts"] == 0.01


def test_reference_export_runs_through_load_as_the_controller(tmp_path):
    from sosmc_gym.controllers import Kelly
    from sosmc_gym.envs.env import RTRobotEnv

    out = export_policy("kelly", tmp_path / "k")
    policy = __import__("sosmc_gym.deploy", fromlist=["load"]).load(out)
    assert policy.kind == "reference"
    ctrl = Kelly(gamma=100.0, alpha=1.0)
    env = RTRobotEnv()
    ctrl.bind_env(env)
    obs, _ = env.reset(seed=0)
    policy.reset()
    for _ in range(100):
        a_pkg = ctrl.act(obs)
        a_dep = policy.act(obs)
        np.testing.assert_array_equal(a_dep, a_pkg)
        obs, *_ = env.step(a_pkg)


def test_manifest_lists_every_file_and_a_changed_file_is_refused(tmp_path):
    from sosmc_gym.deploy import load

    out = export_policy("sosmc", tmp_path / "e")
    manifest = json.loads((out / "MANIFEST.json").read_text())
    listed = set(manifest["files"])
    on_disk = {p.name for p in out.iterdir() if not p.name.startswith(".")} - {"MANIFEST.json"}
    assert listed == on_disk
    load(out)
    doc = json.loads((out / "controller.json").read_text())
    doc["K_s"] = [20.0, 20.0]
    (out / "controller.json").write_text(json.dumps(doc))
    with pytest.raises(SosmcError, match=r"controller\.json does not match its SHA-256"):
        load(out)
    with pytest.raises(SosmcError, match="no export folder"):
        load(tmp_path / "missing")
    # --force over a previous export: its files that this one does not write are gone (no stale network)
    (out / "policy.onnx").write_bytes(b"a previous agent's network")
    export_policy("pd", out, force=True)
    assert not (out / "policy.onnx").exists()
    assert set(json.loads((out / "MANIFEST.json").read_text())["files"]) == on_disk
    assert load(out).law.law == "pd"


def test_reference_policy_without_a_folder_acts_as_the_package_controller():
    from sosmc_gym.controllers import AdaptiveSOSMC
    from sosmc_gym.deploy import reference_policy
    from sosmc_gym.envs.env import RTRobotEnv

    policy = reference_policy("sosmc", gamma=50.0, alpha=1.5)
    ctrl = AdaptiveSOSMC(gamma=50.0, alpha=1.5)
    env = RTRobotEnv()
    obs, _ = env.reset(seed=0)
    policy.reset()
    for _ in range(50):
        a_pkg = ctrl.act(obs)
        np.testing.assert_array_equal(policy.act(obs), a_pkg)
        obs, *_ = env.step(a_pkg)
    with pytest.raises(SosmcError, match="Unknown base controller"):
        reference_policy("sosmcc")


def _main(capsys, *args: str) -> tuple[int, str]:
    from sosmc_gym.cli import main

    code = main(list(args))
    return code, capsys.readouterr().err


def _one_line_error(code: int, err: str, *words: str) -> None:
    assert code == 2, err
    assert err.count("\n") == 1, err
    assert "Traceback" not in err
    for w in words:
        assert w in err


def test_cli_refuses_an_existing_folder_and_bad_input_in_one_line(tmp_path, capsys):
    code, err = _main(capsys, "export", "sosmc", "--out", str(tmp_path / "e"))
    assert code == 0, err
    before = (tmp_path / "e" / "MANIFEST.json").read_bytes()
    _one_line_error(*_main(capsys, "export", "kelly", "--out", str(tmp_path / "e")), "--force")
    assert (tmp_path / "e" / "MANIFEST.json").read_bytes() == before  # untouched
    code, err = _main(capsys, "export", "kelly", "--out", str(tmp_path / "e"), "--force")
    assert code == 0, err
    assert json.loads((tmp_path / "e" / "controller.json").read_text())["law"] == "kelly"
    for bad in ("no_such_policy", "./missing.zip"):
        _one_line_error(*_main(capsys, "export", bad, "--out", str(tmp_path / "x")), bad.lstrip("./"))
        assert not (tmp_path / "x").exists()
    (tmp_path / "file").write_text("x")
    _one_line_error(*_main(capsys, "export", "sosmc", "--out", str(tmp_path / "file")), "not a directory")
    _one_line_error(*_main(capsys, "export", "sosmc", "--out", ""))
    _one_line_error(*_main(capsys, "export", "sosmc", "--env", "RTRobot-v0", "--out", str(tmp_path / "x")), "--env")
    r = subprocess.run([sys.executable, "-m", "sosmc_gym.cli", "export", "pd", "--out", str(tmp_path / "e")],
                       capture_output=True, text=True, timeout=600)  # fmt: skip
    _one_line_error(r.returncode, r.stderr, "--force")  # the console's exit status and stream


def test_the_runtime_modules_import_no_torch_at_module_level():
    """runtime.py, reference.py and __init__.py import the standard library, numpy and sosmc_gym.errors only at
    module level (onnxruntime inside load()); export.py imports torch only inside functions."""
    allowed = {"__future__", "hashlib", "json", "math", "pathlib", "typing", "numpy"}
    for name in ("__init__.py", "runtime.py", "reference.py", "export.py"):
        tree = ast.parse((DEPLOY / name).read_text())
        for node in tree.body:  # module level only
            if isinstance(node, ast.Import):
                mods = [a.name.split(".")[0] for a in node.names]
            elif isinstance(node, ast.ImportFrom):
                mods = ["." if node.level else (node.module or "").split(".")[0]]
            else:
                continue
            for m in mods:
                if name == "export.py":
                    assert m not in ("torch", "stable_baselines3", "sb3_contrib", "onnx", "onnxruntime"), (name, m)
                else:
                    assert m in allowed or m == ".", (name, m)


# ---------------------------------------------------------------------------
# trained agents (rl and deploy extras)


def _need_agent_extras() -> None:
    pytest.importorskip("stable_baselines3")
    pytest.importorskip("onnx")
    pytest.importorskip("onnxruntime")


@pytest.fixture(scope="module")
def turning_export(tmp_path_factory):
    _need_agent_extras()
    return export_policy(TURNING, tmp_path_factory.mktemp("export") / TURNING)


def test_export_folder_of_an_agent(turning_export):
    import onnx

    out = turning_export
    doc = json.loads((out / "policy.json").read_text())
    assert doc["kind"] == "residual"
    assert doc["name"] == TURNING
    model = onnx.load(str(out / "policy.onnx"))
    onnx.checker.check_model(model, full_check=True)
    assert doc["onnx"]["opset"] == max(o.version for o in model.opset_import if o.domain in ("", "ai.onnx"))
    assert [i.name for i in model.graph.input] == ["obs"]
    assert [o.name for o in model.graph.output] == ["action"]
    c = doc["observation"]
    assert c["kind"] == "turning"
    assert c["sigma"] == "turning_sense"
    assert c["clip"] == 10.0
    assert len(c["names"]) == 21 == doc["onnx"]["n_obs"]
    assert c["names"][0] == "r/scaled"
    assert [f["name"] for f in c["features"]] == c["names"]
    assert c["features"][0] == {"name": "r/scaled", "source": "r", "unit": "m", "divisor": 0.5}
    assert doc["action"]["scale"] == [30.0, 20.0]
    assert json.loads((out / "controller.json").read_text())["law"] == "sosmc"


def _replay(policy, vectors: dict) -> None:
    """The runtime on the torch policy's recorded episode: observation, network output and action."""
    policy.reset()
    for k in range(len(vectors["a"])):
        action = policy.act(vectors["measurement"][k])
        np.testing.assert_allclose(policy.last_obs, vectors["obs"][k], rtol=0, atol=1e-6)
        np.testing.assert_allclose(policy.last_output, vectors["a"][k], rtol=0, atol=ACTION_TOL)
        np.testing.assert_allclose(action, vectors["action"][k], rtol=0, atol=ACTION_TOL)


def test_runtime_replays_the_torch_episode_vectors(turning_export):
    from sosmc_gym.deploy import load

    _replay(load(turning_export), _loadmat(turning_export / "episode.mat"))


class _Recorder(gym.Wrapper):
    """The RTRobot measurement and action under the agent's wrappers."""

    def reset(self, **kw):
        obs, info = self.env.reset(**kw)
        self.last_obs = np.asarray(obs, dtype=np.float64)
        return obs, info

    def step(self, action):
        self.last_action = np.asarray(action, dtype=np.float64)
        out = self.env.step(action)
        self.last_obs = np.asarray(out[0], dtype=np.float64)
        return out


def _episode_parity(agent, policy, ctx, seed: int) -> tuple[float | None, float | None]:
    """One episode of the torch agent on ``ctx`` with the exported policy fed the same measurements (actions
    within :data:`ACTION_TOL` at every sample), then the exported policy alone in closed loop: both RMS."""
    from sosmc_gym.envs.env import RTRobotEnv
    from sosmc_gym.policies.agents import LoadedAgent

    meta = copy.deepcopy(agent.metadata)  # the base starts from the draw's estimate, as the leaderboard's
    meta["wrappers"]["residual"]["base_kwargs"] = {**meta["wrappers"]["residual"].get("base_kwargs", {}),
                                                   "theta_hat0": tuple(ctx.theta_hat0)}  # fmt: skip
    torch_agent = LoadedAgent(agent.model, meta, name=agent.name, obs_normalization=agent.obs_normalization)
    raw = RTRobotEnv(context=ctx)
    rec = _Recorder(raw)
    env = torch_agent.wrap_env(rec)
    obs, _ = env.reset(seed=seed)
    clock = {"period": raw.trajectory.period, "horizon": raw.n_steps * raw.Ts}
    policy.reset(theta_hat0=ctx.theta_hat0, **clock)
    start, n = True, 0
    while True:
        a_torch, _ = torch_agent.predict(np.asarray(obs)[None, :], episode_start=np.array([start]))
        start = False
        a_dep = policy.act(rec.last_obs)
        np.testing.assert_allclose(policy.last_output, np.asarray(a_torch).reshape(-1), rtol=0, atol=ACTION_TOL)
        obs, _, terminated, truncated, _ = env.step(np.asarray(a_torch).reshape(-1))
        np.testing.assert_allclose(a_dep, rec.last_action, rtol=0, atol=ACTION_TOL)
        n += 1
        if terminated or truncated:
            break
    assert n == raw.n_steps or raw.result().diverged
    rms_torch = raw.result().rms_r
    alone = RTRobotEnv(context=ctx)
    m, _ = alone.reset(seed=seed)
    policy.reset(theta_hat0=ctx.theta_hat0, **clock)
    while True:
        m, _, terminated, truncated, _ = alone.step(policy.act(m))
        if terminated or truncated:
            break
    return rms_torch, alone.result().rms_r


def _assert_rms_agree(rms_torch, rms_exported) -> None:
    assert (rms_torch is None) == (rms_exported is None)
    if rms_torch is not None:
        assert math.isclose(rms_exported, rms_torch, rel_tol=1e-3), (rms_torch, rms_exported)  # 3 significant digits


def test_parity_on_the_nominal_task(turning_export):
    from sosmc_gym.bench.suite2.sets import get_set
    from sosmc_gym.deploy import load
    from sosmc_gym.policies.agents import load_agent

    draw = get_set("nominal").draws[0]
    _assert_rms_agree(*_episode_parity(load_agent(TURNING), load(turning_export), draw.context, draw.seed))


def test_the_runtime_imports_and_acts_without_torch(turning_export, tmp_path):
    """A python in which torch and Stable-Baselines3 cannot be imported loads the folder and acts."""
    code = f"""
import sys
sys.modules['torch'] = None
sys.modules['stable_baselines3'] = None
sys.modules['sb3_contrib'] = None
import numpy as np
from scipy.io import loadmat
from sosmc_gym.deploy import load
p = load({str(turning_export)!r})
m = loadmat({str(turning_export / "episode.mat")!r})
p.reset()
err = max(float(np.abs(p.act(m["measurement"][k]) - m["action"][k]).max()) for k in range(50))
assert err <= {ACTION_TOL!r}, err
assert sys.modules['torch'] is None
print("acted", p.kind, err)
"""
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300, cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    assert r.stdout.startswith("acted residual")


# ---------------------------------------------------------------------------
# the other kinds of agent: memory and the full observation's clock, a direct SAC, VecNormalize statistics


def _save_with_metadata(model, path: Path, wrappers: dict, algo: str, task: str) -> Path:
    """``model`` saved as ``path.zip`` with the sosmc-gym metadata ``path.json`` beside it."""
    model.save(path)  # SB3 adds .zip
    meta = {"metadata_version": 1, "algo": algo, "task": task, "wrappers": wrappers}
    path.with_suffix(".json").write_text(json.dumps(meta))
    return path.with_suffix(".zip")


def test_full_observation_with_memory_and_a_direct_sac(tmp_path):
    _need_agent_extras()
    import stable_baselines3 as sb3

    from sosmc_gym.deploy import load
    from sosmc_gym.envs.env import RTRobotEnv
    from sosmc_gym.envs.wrappers import ResidualAction, ScaledObservation

    wrappers = {"residual": {"base": "kelly", "base_kwargs": {"gamma": 100.0, "alpha": 1.3}, "scale": [10.0, 20.0]},
                "observation": "full", "history": 2}  # fmt: skip
    env = ResidualAction(RTRobotEnv(), base="kelly", scale=(10.0, 20.0), history=2, gamma=100.0, alpha=1.3)
    ppo = sb3.PPO("MlpPolicy", env, seed=3, device="cpu")
    zp = _save_with_metadata(ppo, tmp_path / "res", wrappers, "ppo", "RTRobotResidual-v0")
    out = export_policy(str(zp), tmp_path / "res_export")
    doc = json.loads((out / "policy.json").read_text())
    assert doc["observation"]["history"] == 2
    assert len(doc["observation"]["names"]) == 26 + 2 * 8
    assert [f["name"] for f in doc["observation"]["features"]] == doc["observation"]["names"]
    assert doc["observation"]["features"][26 + 8]["source"].startswith("u_base_F/50N, 2 sample(s) back")
    assert json.loads((out / "controller.json").read_text())["theta_hat0"] == pytest.approx([19.5, 6.5, 32.5 / 3])
    ep = _loadmat(out / "episode.mat")
    assert np.abs(ep["obs"][:, 23:26]).max() > 0.5  # the clock moves, and the memory fills
    assert np.abs(ep["obs"][5:, 26:]).max() > 0
    _replay(load(out), ep)

    sac = sb3.SAC("MlpPolicy", ScaledObservation(RTRobotEnv()), seed=4, device="cpu")
    zp = _save_with_metadata(sac, tmp_path / "direct", {"residual": None, "observation": "scaled"}, "sac",
                            "RTRobot-v0")
    out = export_policy(str(zp), tmp_path / "direct_export")
    doc = json.loads((out / "policy.json").read_text())
    assert doc["kind"] == "direct"
    assert not (out / "controller.json").exists()
    _replay(load(out), _loadmat(out / "episode.mat"))


def test_vecnormalize_statistics_are_part_of_the_contract(tmp_path):
    _need_agent_extras()
    import stable_baselines3 as sb3
    from stable_baselines3.common.vec_env import DummyVecEnv, VecNormalize

    from sosmc_gym.deploy import load
    from sosmc_gym.envs.wrappers import make_residual_env

    def make():
        return make_residual_env(observation="invariant")

    venv = VecNormalize(DummyVecEnv([make]), norm_reward=False)
    venv.obs_rms.mean = np.linspace(-0.5, 0.5, 21)
    venv.obs_rms.var = np.linspace(0.5, 2.0, 21)
    model = sb3.PPO("MlpPolicy", venv, seed=5, device="cpu")
    model.save(tmp_path / "zoo.zip")
    venv.save(tmp_path / "vecnormalize.pkl")
    out = export_policy(str(tmp_path / "zoo.zip"), tmp_path / "zoo_export")
    norm = json.loads((out / "policy.json").read_text())["observation"]["normalization"]
    assert norm["mean"] == pytest.approx(np.linspace(-0.5, 0.5, 21).tolist())
    ep = _loadmat(out / "episode.mat")
    _replay(load(out), ep)


# ---------------------------------------------------------------------------
# slow: every shipped agent on the first draw of every suite-2.0 set


@pytest.mark.slow
@pytest.mark.parametrize("name", SHIPPED)
def test_parity_of_every_shipped_agent_on_the_first_draw_of_every_set(tmp_path, name):
    _need_agent_extras()
    from sosmc_gym.bench.suite2.sets import SETS
    from sosmc_gym.deploy import load
    from sosmc_gym.policies.agents import load_agent

    out = export_policy(name, tmp_path / name)
    doc = json.loads((out / "policy.json").read_text())
    if doc["onnx"]["recurrent"]:
        import onnx

        g = onnx.load(str(out / "policy.onnx")).graph
        assert [i.name for i in g.input] == ["obs", "h", "c"]
        assert [o.name for o in g.output][1:] == ["h_out", "c_out"]
    agent, policy = load_agent(name), load(out)
    _replay(policy, _loadmat(out / "episode.mat"))
    for draw_set in SETS.values():
        draw = draw_set.draws[0]
        rms_t, rms_e = _episode_parity(agent, policy, draw.context, draw.seed)
        _assert_rms_agree(rms_t, rms_e)
