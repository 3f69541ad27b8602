"""What an alpha x tau_e atlas says about the paper's claims (a) to (d): ``python benchmarks/atlas_claims.py DIR``.

Reads the ``atlas.csv`` and ``boundary.csv`` of ``sosmc-gym atlas --out DIR`` (x = ``alpha``, y = ``tau_e`` of
both motors) and prints, per policy: the stable share of the map; the smallest stable ``alpha`` (the
bisected edge) at the row nearest the nominal ``tau_e`` = 2.5 ms and its range over all rows; the
``tau_e`` onset (the first diverged grid point above the nominal row, walking up the column) at
``alpha`` = 0.5, 0.7, 1, 1.5, 2 (nearest columns); and for every pair of policies the cells where one is
stable and the other diverged. Then, from ``evaluate`` runs at exact points: the RMS at the nominal
point and at ``alpha`` = 0.7 with ``tau_e`` = 5 ms (two model errors at once, issue 18), and the
median ratio of the RMS of each adaptive policy to ``sosmc gamma=0`` over the cells where both are
stable, split at ``alpha`` = 1 (claim (b): the larger the error, the more adaptation helps).
"""

from __future__ import annotations

import argparse
import csv
import json
import sys
from collections import defaultdict
from pathlib import Path

import numpy as np

from sosmc_gym.bench.atlas.spec import PolicySpec
from sosmc_gym.controllers import make_controller
from sosmc_gym.envs.evaluation import evaluate
from sosmc_gym.sim.context import Context

TAU_E_NOMINAL = 2.5e-3  # [s]


def _load(d: Path) -> tuple[dict, dict, list[dict]]:
    meta = json.loads((d / "atlas.json").read_text())
    with open(d / "atlas.csv", encoding="utf-8") as fh:
        rows = list(csv.DictReader(fh))
    with open(d / "boundary.csv", encoding="utf-8") as fh:
        edges = list(csv.DictReader(fh))
    grids: dict[str, np.ndarray] = {}
    xs, ys = np.array(meta["xs"]), np.array(meta["ys"])
    for r in rows:
        g = grids.setdefault(r["policy"], np.full((len(ys), len(xs)), np.nan))
        g[int(r["iy"]), int(r["ix"])] = float(r["rms"]) if r["rms"] else np.nan
    return meta, grids, edges


def _point(label: str, base: Context, alpha: float, tau_e: float) -> float | None:
    spec = PolicySpec.parse(label.replace(" gamma=", ":gamma="))
    ctx = base.replace(alpha=alpha, **{"motor_r.tau_e": tau_e, "motor_phi.tau_e": tau_e})
    ctrl = make_controller(spec.name, theta_hat0=ctx.theta_hat0, u_max=ctx.u_max, **dict(spec.options))
    res = evaluate(ctrl, context=ctx)
    return res.rms


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("dir", type=Path, help="an atlas directory (alpha x tau_e)")
    args = p.parse_args(argv)
    meta, grids, edges = _load(args.dir)
    if meta["x"]["feature"] != "alpha" or meta["y"]["sets"] != ["motor_r.tau_e", "motor_phi.tau_e"]:
        print("expected x = alpha and y = tau_e of both motors", file=sys.stderr)
        return 2
    xs, ys = np.array(meta["xs"]), np.array(meta["ys"])
    base = Context.from_dict(meta["base_context"])
    iy0 = int(np.argmin(np.abs(np.log(ys / TAU_E_NOMINAL))))
    by_policy = defaultdict(list)
    for e in edges:
        by_policy[e["policy"]].append(e)
    print(f"atlas {len(xs)} x {len(ys)}: alpha {xs[0]:g} .. {xs[-1]:g}, tau_e {ys[0] * 1e3:g} .. {ys[-1] * 1e3:g} ms; "
          f"nominal row tau_e = {ys[iy0] * 1e3:.3g} ms")  # fmt: skip
    for label, g in grids.items():
        ok = np.isfinite(g)
        low = [e for e in by_policy[label] if e["unstable_side"] == "low"]
        at0 = [float(e["edge"]) for e in low if int(e["iy"]) == iy0]
        all_low = [float(e["edge"]) for e in low]
        print(f"\n{label}: stable on {100 * ok.mean():.1f} % of the map")
        if at0:
            print(f"  smallest stable alpha at tau_e = {ys[iy0] * 1e3:.3g} ms: {max(at0):.4g}; over all rows "
                  f"{min(all_low):.4g} .. {max(all_low):.4g}")  # fmt: skip
        elif ok[iy0, 0]:
            print(f"  stable down to alpha = {xs[0]:g} at tau_e = {ys[iy0] * 1e3:.3g} ms")
        for a in (0.5, 0.7, 1.0, 1.5, 2.0):
            ix = int(np.argmin(np.abs(np.log(xs / a))))
            col = ok[:, ix]
            if not col[iy0]:
                print(f"  alpha = {xs[ix]:.3g}: diverged at the nominal tau_e")
                continue
            up = np.flatnonzero(~col[iy0:])
            onset = f"{ys[iy0 + up[0]] * 1e3:.3g} ms" if up.size else f"> {ys[-1] * 1e3:g} ms"
            print(f"  alpha = {xs[ix]:.3g}: tau_e onset {onset}")
    labels = list(grids)
    print()
    for i, a in enumerate(labels):
        for b in labels[i + 1 :]:
            ga, gb = np.isfinite(grids[a]), np.isfinite(grids[b])
            print(f"{a} stable, {b} diverged: {int((ga & ~gb).sum())} cells; the reverse: {int((~ga & gb).sum())}")
    g0 = grids.get("sosmc gamma=0")
    if g0 is not None:
        print()
        for label, g in grids.items():
            if label == "sosmc gamma=0":
                continue
            both = np.isfinite(g) & np.isfinite(g0)
            ratio = g / g0
            lo = ratio[both & (xs[None, :] < 1.0)]
            hi = ratio[both & (xs[None, :] > 1.0)]
            print(f"median rms({label}) / rms(sosmc gamma=0) where both are stable: alpha < 1: {np.median(lo):.3g} "
                  f"({lo.size} cells), alpha > 1: {np.median(hi):.3g} ({hi.size} cells)")  # fmt: skip
    print()
    for label in labels:
        nom = _point(label, base, 1.0, TAU_E_NOMINAL)
        two = _point(label, base, 0.7, 2 * TAU_E_NOMINAL)
        fmt = (lambda v: "diverged" if v is None else f"{v * 1e6:.1f} um")  # noqa: E731
        ratio = "" if nom is None or two is None else f" ({two / nom:.2f}x)"
        print(f"{label}: rms at alpha 1, tau_e 2.5 ms: {fmt(nom)}; at alpha 0.7, tau_e 5 ms: {fmt(two)}{ratio}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
