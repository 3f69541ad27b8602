"""``sosmc-gym export``: a policy as a self-contained folder (ONNX actor, base controller, observation contract)."""

from __future__ import annotations

import argparse

from ..argtypes import nonempty_path, nonempty_str

EXAMPLES = """\
examples:
  sosmc-gym export ppo_residual_sosmc_suite2_turning --out exported       # a shipped agent
  sosmc-gym export runs/a/final.zip --out exported                        # a model file (metadata beside it)
  sosmc-gym export sosmc --out sosmc_export                               # a reference controller: JSON + vectors

then, with numpy and onnxruntime only:
  python -c "from sosmc_gym.deploy import load; p = load('exported'); print(p.act([0.5] + [0.0] * 13))"
"""


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.epilog = EXAMPLES
    p.add_argument("policy", type=nonempty_str, metavar="NAME|MODEL.zip",
                   help="a shipped agent's name, a model file (.zip), or a reference controller "
                        "(sosmc, sosmc_modified, kelly, pd at gamma = 100, alpha = 1)")  # fmt: skip
    p.add_argument("--out", "-o", type=nonempty_path, required=True, metavar="DIR",
                   help="the export folder (policy.onnx, policy.json, controller.json, reference and episode "
                        "vectors .mat/.csv, MANIFEST.json); must be new or empty")  # fmt: skip
    p.add_argument("--env", default=None, metavar="ID", type=nonempty_str,
                   help="the registered id a model file without metadata was trained on (when its spaces fit "
                        "several tasks)")  # fmt: skip
    p.add_argument("--force", action="store_true", help="overwrite the files of an existing export folder")


def run(args: argparse.Namespace) -> int:
    """Write the export folder and print one line naming it; returns 0."""
    from ..deploy.export import export_policy

    out = export_policy(args.policy, args.out, force=args.force, env_id=args.env)
    print(f"exported {args.policy} to {out}")
    return 0
