"""The packed buffers have one named layout each, and the code uses it.

:data:`sosmc_gym.sim.kernel.LAYOUTS` lists every field of every packed buffer (observation,
the scalar step's float/int buffers, history and configuration, the info values, the batched
step's output, the plant vector, the state) with its named offset and width. Each layout must
be a partition of its buffer: distinct names and offsets, contiguous, covering the length. The
environment's buffers must have those lengths, and what its public accessors return must be
what the named offsets address. The kernels index the packed arrays only through those names:
no literal offset (issue 12).
"""

from __future__ import annotations

import ast
from pathlib import Path

import numpy as np
import pytest

from sosmc_gym.controllers import AdaptiveSOSMC
from sosmc_gym.controllers.laws import D_E, D_THETA_HAT_DOT, N_CTRL_STATE, N_DIAG, N_THETA, S_S, S_THETA_HAT, S_Z
from sosmc_gym.envs.env import RTRobotEnv
from sosmc_gym.sim import kernel as K
from sosmc_gym.sim.context import Context
from sosmc_gym.sim.params import (
    G_GAMMA,
    G_K_D,
    G_K_P,
    G_K_S,
    G_LAMBDA,
    G_MODIFIED,
    G_OMEGA,
    G_PHI,
    G_TAU_CLIP,
    G_THETA_HAT0,
    N_GAINS,
    GainParams,
    PlantParams,
)

#: Layouts defined outside the kernel module, written out here (field, offset, width).
OTHER_LAYOUTS = {
    "gains": (N_GAINS, (
        ("K_p", G_K_P, 2), ("K_d", G_K_D, 2), ("Omega", G_OMEGA, 2), ("Lambda", G_LAMBDA, 2), ("K_s", G_K_S, 2),
        ("Phi", G_PHI, 2), ("Gamma", G_GAMMA, 3), ("tau_clip", G_TAU_CLIP, 1), ("modified", G_MODIFIED, 1),
        ("theta_hat0", G_THETA_HAT0, 3),
    )),
    "controller_state": (N_CTRL_STATE, (("z_or_w", S_Z, 2), ("s", S_S, 2), ("theta_hat", S_THETA_HAT, N_THETA))),
    "controller_diag": (N_DIAG, (("s_dot_or_v", D_E, 2), ("theta_hat_dot", D_THETA_HAT_DOT, N_THETA))),
}  # fmt: skip
ALL_LAYOUTS = {**K.LAYOUTS, **OTHER_LAYOUTS}


def partition_problems(length: int, fields: tuple[tuple[str, int, int], ...]) -> list[str]:
    """Why ``fields`` do not partition ``range(length)`` (empty if they do)."""
    problems = []
    names = [f[0] for f in fields]
    if len(set(names)) != len(names):
        problems.append(f"duplicate names {sorted(n for n in set(names) if names.count(n) > 1)}")
    offsets = [f[1] for f in fields]
    if len(set(offsets)) != len(offsets):
        problems.append(f"duplicate offsets {sorted(o for o in set(offsets) if offsets.count(o) > 1)}")
    end = 0
    for name, offset, width in sorted(fields, key=lambda f: f[1]):
        if width < 1:
            problems.append(f"{name}: width {width} < 1")
        if offset != end:
            problems.append(f"{name} starts at {offset}, the previous field ends at {end} (gap or overlap)")
        end = offset + width
    if end != length:
        problems.append(f"the fields end at {end}, the buffer has length {length}")
    return problems


def test_partition_check_catches_bad_layouts() -> None:
    """The checker itself: a gap, an overlap, a duplicate and a short cover are each reported."""
    assert partition_problems(4, (("a", 0, 2), ("b", 2, 2))) == []
    assert partition_problems(4, (("a", 0, 1), ("b", 2, 2)))  # gap
    assert partition_problems(4, (("a", 0, 3), ("b", 2, 2)))  # overlap
    assert partition_problems(4, (("a", 0, 2), ("a", 2, 2)))  # duplicate name
    assert partition_problems(5, (("a", 0, 2), ("b", 2, 2)))  # does not cover


@pytest.mark.parametrize("name", sorted(ALL_LAYOUTS))
def test_layout_is_a_partition_of_its_buffer(name: str) -> None:
    length, fields = ALL_LAYOUTS[name]
    assert partition_problems(length, fields) == []


def test_layout_fields_are_listed_in_order() -> None:
    for name, (_, fields) in K.LAYOUTS.items():
        assert [f[1] for f in fields] == sorted(f[1] for f in fields), name


def test_observation_layout_matches_the_names() -> None:
    obs_fields = K.LAYOUTS["obs"][1]
    flat = [f"{n}[{j}]" for n, _, w in obs_fields for j in range(w)]
    assert len(flat) == len(K.OBS_NAMES) == K.N_OBS
    # the O_* offsets address the named observation entries
    assert K.OBS_NAMES[K.O_R] == "r"
    assert K.OBS_NAMES[K.O_PHI_DOT] == "phi_dot"
    assert K.OBS_NAMES[K.O_Q_D : K.O_Q_D + 2] == ("r_d", "phi_d")
    assert K.OBS_NAMES[K.O_Q_DDOT_D : K.O_Q_DDOT_D + 2] == ("r_ddot_d", "phi_ddot_d")
    assert K.OBS_NAMES[K.O_QBAR : K.O_QBAR_DOT + 2] == ("rbar", "phibar", "rbar_dot", "phibar_dot")


def test_plant_vector_uses_the_plant_layout() -> None:
    p = PlantParams(theta1=11.0, theta2=2.0, theta3=7.0, rigid=True)
    a = p.as_array()
    assert a.shape == (K.LAYOUTS["plant"][0],)
    m = p.motor
    expected = {
        "theta1": 11.0, "theta2": 2.0, "theta3": 7.0, "k_m": m.k_m, "R": m.R, "L": m.L, "i_r": m.i_r,
        "i_phi": m.i_phi, "rigid": 1.0, "k_m_phi": m.k_m, "R_phi": m.R, "L_phi": m.L, "F_v": (0.0, 0.0),
        "F_c": (0.0, 0.0), "v_s": (1e-3, 1e-3), "d0": (0.0, 0.0), "d1": (0.0, 0.0), "f_d": (0.0, 0.0),
        "p_d": (0.0, 0.0),
    }  # fmt: skip
    for name, offset, width in K.LAYOUTS["plant"][1]:
        assert list(a[offset : offset + width]) == list(np.atleast_1d(expected[name])), name
    # a context's vector: each feature at its offset
    ctx = Context().replace(**{
        "motor_phi.R": 2.0, "motor_phi.L": 5e-3, "motor_phi.k_m": 0.08, "friction_r.F_v": 3.0, "friction_phi.F_c": 0.5,
        "friction_phi.v_s": 2e-3, "disturbance_r.d0": 1.5, "disturbance_phi.d1": -2.0, "disturbance_phi.f_d": 0.7,
        "disturbance_r.p_d": 0.3, "payload": 1.0,
    })  # fmt: skip
    v = ctx.plant_vector()
    off = {name: offset for name, offset, _ in K.LAYOUTS["plant"][1]}
    assert v[off["theta1"]] == 15.51 + 1.0
    assert (v[off["R_phi"]], v[off["L_phi"]], v[off["k_m_phi"]]) == (2.0, 5e-3, 0.08)
    assert (v[off["R"]], v[off["L"]]) == (1.6, 4e-3)
    assert (v[off["F_v"]], v[off["F_c"] + 1], v[off["v_s"] + 1]) == (3.0, 0.5, 2e-3)
    assert (v[off["d0"]], v[off["d1"] + 1], v[off["f_d"] + 1], v[off["p_d"]]) == (1.5, -2.0, 0.7, 0.3)


def test_gain_vector_uses_the_gain_layout() -> None:
    g = GainParams(K_p=(1.0, 2.0), Lambda=(3.0, 4.0), tau_clip=5.0).as_array(gamma=2.0, alpha=0.5, modified=True)
    assert g.shape == (N_GAINS,)
    assert list(g[G_K_P : G_K_P + 2]) == [1.0, 2.0]
    assert list(g[G_LAMBDA : G_LAMBDA + 2]) == [3.0, 4.0]
    assert list(g[G_GAMMA : G_GAMMA + 3]) == [20.0, 2.0, 2.0]
    assert (g[G_TAU_CLIP], g[G_MODIFIED]) == (5.0, 1.0)
    assert list(g[G_THETA_HAT0 : G_THETA_HAT0 + 3]) == [7.5, 2.5, 0.5 * (25.0 / 3.0)]


def test_env_buffers_follow_the_layouts() -> None:
    """The scalar env's packed buffers have the layouts' lengths and hold, at the named offsets,
    what its public accessors and ``info`` report (tests may read the env's internals)."""
    env = RTRobotEnv(quantization=(1e-6, 2e-6), reward_clip=3.0, control_cost_weight=0.25)
    ctrl = AdaptiveSOSMC(gamma=10.0)
    obs, _ = env.reset(seed=0)
    for _ in range(7):
        obs, _, _, _, info = env.step(ctrl.predict(obs)[0])
    fbuf, ibuf, hist = env._fbuf, env._ibuf, env._hist
    assert fbuf.shape == (1, K.N_FBUF)
    assert ibuf.shape == (1, K.N_IBUF)
    assert hist.shape == (env.n_steps + 1, K.N_HIST)
    k = env.k
    assert k == 7 == ibuf[0, K.I_K]
    np.testing.assert_array_equal(fbuf[0, K.F_X : K.F_X + 6], env.state)
    np.testing.assert_array_equal(hist[k, K.H_X : K.H_X + 6], env.state)
    np.testing.assert_array_equal(fbuf[0, K.F_ERR : K.F_ERR + 2], env.metric_errors)
    np.testing.assert_array_equal(hist[k, K.H_ERR : K.H_ERR + 2], env.metric_errors)
    np.testing.assert_array_equal(fbuf[0, K.F_U : K.F_U + 2], info["u"])
    np.testing.assert_array_equal(hist[k - 1, K.H_U : K.H_U + 2], info["u"])
    assert ibuf[0, K.I_N_EVALS] == info["n_rhs_evals"]
    assert ibuf[0, K.I_STATUS] == env.status == 0
    values = fbuf[0, K.F_VALUES : K.F_VALUES + K.N_VALUES]
    for key, offset in (("q_d", K.V_Q_D), ("qbar", K.V_QBAR), ("u", K.V_U), ("f", K.V_F)):
        np.testing.assert_array_equal(values[offset : offset + 2], info[key])
    cfg = env._kernel_config()
    assert cfg.shape == (K.N_CFG,)
    assert list(cfg[K.C_U_MAX : K.C_U_MAX + 2]) == list(env.u_max)
    assert (cfg[K.C_TS], cfg[K.C_RTOL], cfg[K.C_ATOL]) == (env.Ts, env.rtol, env.atol)
    assert cfg[K.C_INV_L2] == 1.0 / env.reward_length_scale**2
    assert (cfg[K.C_REWARD_CLIP], cfg[K.C_CONTROL_COST_WEIGHT]) == (3.0, 0.25)
    assert list(cfg[K.C_QUANT : K.C_QUANT + 2]) == [1e-6, 2e-6]


#: Per module, the names under which it holds a packed array (observation, plant state, ODE
#: coefficients, plant/gain vector, controller state/diagnostics, the integrator's lane buffer).
PACKED_NAMES = {
    "sosmc_gym/controllers/laws.py": {"obs", "st", "state", "diag", "g", "gains"},
    "sosmc_gym/controllers/base.py": {"_state", "_diag", "_gains", "_gain_row", "_gain_rows"},
    "sosmc_gym/controllers/adaptation.py": {"gains"},
    "sosmc_gym/sim/dynamics.py": {"x", "c", "p"},
    "sosmc_gym/sim/integrate.py": {"x", "c", "p", "X", "Cf", "S"},
}
ROOT = Path(__file__).resolve().parents[1]


def _is_int(node: ast.AST) -> bool:
    return isinstance(node, ast.Constant) and type(node.value) is int


def _literal_offset(node: ast.AST | None) -> bool:
    """An index that is a literal, or arithmetic on literals without any named (UPPER_CASE) offset."""
    if node is None:
        return False
    if _is_int(node):
        return True
    if isinstance(node, (ast.BinOp, ast.UnaryOp)):
        parts = list(ast.walk(node))
        named = any(isinstance(n, ast.Name) and n.id.lstrip("_")[:1].isupper() for n in parts)
        return not named and any(_is_int(n) for n in parts)
    return False


def _subscripted_name(node: ast.Subscript) -> str | None:
    v = node.value
    return v.id if isinstance(v, ast.Name) else v.attr if isinstance(v, ast.Attribute) else None


def _index_parts(node: ast.Subscript) -> list[ast.AST]:
    parts = list(node.slice.elts) if isinstance(node.slice, ast.Tuple) else [node.slice]
    flat: list[ast.AST] = []
    for p in parts:
        flat.extend([p.lower, p.upper] if isinstance(p, ast.Slice) else [p])
    return flat


def literal_offsets(source: str, packed: set[str]) -> list[str]:
    """Where ``source`` indexes an array named in ``packed`` by a literal offset, or loops over a
    literal count ``for j in range(6)`` to index one by the bare loop variable."""
    found = []
    tree = ast.parse(source)
    for node in ast.walk(tree):
        if (
            isinstance(node, ast.Subscript)
            and _subscripted_name(node) in packed
            and any(_literal_offset(p) for p in _index_parts(node))
        ):
            found.append(f"line {node.lineno}: {ast.unparse(node)}")
        if (
            isinstance(node, ast.For)
            and isinstance(node.target, ast.Name)
            and isinstance(node.iter, ast.Call)
            and isinstance(node.iter.func, ast.Name)
            and node.iter.func.id == "range"
            and len(node.iter.args) == 1
            and _is_int(node.iter.args[0])
        ):
            var = node.target.id
            for sub in ast.walk(ast.Module(body=node.body, type_ignores=[])):
                if (
                    isinstance(sub, ast.Subscript)
                    and _subscripted_name(sub) in packed
                    and any(isinstance(p, ast.Name) and p.id == var for p in _index_parts(sub))
                ):
                    n = node.iter.args[0].value
                    found.append(f"line {node.lineno}: for {var} in range({n}): {ast.unparse(sub)}")
    return found


def test_literal_offset_check_catches_literals() -> None:
    """The checker itself, on the patterns issue 12 found: each is reported, the named forms are not."""
    packed = {"obs", "st", "X", "diag"}
    for bad in (
        "r = obs[i, 0]",
        "y = st[4] + st[5]",
        "th = st[S_THETA_HAT:7]",
        "d = diag[:, 2:5]",
        "diag[i, 2 + j] = 0.0",
        "for j in range(6):\n    X[i, j] = 0.0",
        "for j in range(4):\n    st[j] = 0.0",
    ):
        assert literal_offsets(bad, packed), bad
    for good in (
        "r = obs[i, O_R]",
        "y = st[S_THETA_HAT] + st[S_THETA_HAT + 1]",
        "th = st[S_THETA_HAT : S_THETA_HAT + N_THETA]",
        "diag[i, D_THETA_HAT_DOT + j] = 0.0",
        "for j in range(N_STATE):\n    X[i, j] = 0.0",
        "for j in range(2):\n    st[S_Z + j] = 0.0",
        "u[i, 0] = Y[0, 1]",
    ):
        assert literal_offsets(good, packed) == [], good


@pytest.mark.parametrize("path", sorted(PACKED_NAMES))
def test_kernels_index_packed_arrays_by_name(path: str) -> None:
    """Each offset into a packed array is defined in one place (the ``O_*``, ``X_*``, ``C_*``,
    ``G_*``, ``S_*``, ``D_*`` constants, the lane fields ``_F*``); the kernels use the names."""
    assert literal_offsets((ROOT / path).read_text(), PACKED_NAMES[path]) == []
