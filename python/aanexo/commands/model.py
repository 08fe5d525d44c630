"""``aanexo model``: show, check and export robot models."""

from __future__ import annotations

import argparse
import sys

from aanexo.commands._common import UsageError, output_path
from aanexo.model import BUNDLED, load_model

MODEL_HELP = f"a .toml or .urdf model file, or a bundled name ({', '.join(BUNDLED)})"


def show(args: argparse.Namespace) -> int:
    print(load_model(args.model).summary())
    return 0


def _identified_warnings(path: str) -> list[str]:
    """For a model written by ``aanexo identify`` (an identification.json beside it): a warning
    per joint on which it predicts its own fitting data worse than the prior, beyond the
    tolerance ``aanexo identify`` refuses such a fit at (an identification written before that
    check was refused)."""
    import json
    from pathlib import Path

    p = Path(path)
    js = p.parent / "identification.json"
    if not (p.is_file() and js.is_file()):
        return []
    try:
        if not p.read_text(encoding="utf-8").startswith("# Identified by aanexo identify"):
            return []
        fit = json.loads(js.read_text(encoding="utf-8"))["residual_rms"]["fit"]
        ours, prior = fit["identified"], fit["prior"]
    except (OSError, ValueError, KeyError, TypeError):
        return []
    from aanexo.identify.identification import WORSE_TOLERANCE, WORSE_TOLERANCE_OF_LIMIT

    model = load_model(path)
    out = []
    for j, (a, b) in enumerate(zip(ours, prior, strict=False)):
        limit = float(model.effort_limits[j]) if j < model.dof else 0.0
        if (
            a is not None
            and b is not None
            and a > b * (1 + WORSE_TOLERANCE) + (WORSE_TOLERANCE_OF_LIMIT * limit)
        ):
            out.append(
                f"joint {j + 1} ({model.joint_names[j]}): {js} says this identified model "
                f"predicts its own fitting data worse than the prior (RMS error {a:.3g} N·m "
                f"against {b:.3g}); identify again (aanexo identify refuses such a fit now)"
            )
    return out


def check(args: argparse.Namespace) -> int:
    model = load_model(args.model)
    warnings = model.validate() + _identified_warnings(args.model)
    for w in warnings:
        print(f"{args.model}: warning: {w}", file=sys.stderr)
    print(f"{args.model}: ok ({model.dof} joints, {len(warnings)} warnings)")
    return 0


def export_urdf(args: argparse.Namespace) -> int:
    model = load_model(args.model)
    out = output_path(args.output)
    try:
        model.to_urdf(out)
    except OSError as e:
        raise UsageError(f"{out}: cannot write ({e.strerror})") from None
    print(f"wrote {out}")
    return 0


def register(sub) -> None:
    model = sub.add_parser("model", help="inspect, check and convert robot models")
    msub = model.add_subparsers(dest="action", metavar="ACTION", required=True)
    p = msub.add_parser("show", help="print a model's links, masses, limits and warnings")
    p.add_argument("model", nargs="?", default="paper", metavar="MODEL", help=MODEL_HELP)
    p.set_defaults(func=show)
    p = msub.add_parser("check", help="validate a model file (warnings on stderr)")
    p.add_argument("model", metavar="MODEL", help=MODEL_HELP)
    p.set_defaults(func=check)
    p = msub.add_parser("export-urdf", help="write a model as URDF")
    p.add_argument("model", nargs="?", default="paper", metavar="MODEL", help=MODEL_HELP)
    p.add_argument("-o", "--output", required=True, metavar="FILE", help="URDF file to write")
    p.set_defaults(func=export_urdf)
