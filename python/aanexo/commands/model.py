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


def check(args: argparse.Namespace) -> int:
    model = load_model(args.model)
    for w in model.validate():
        print(f"{args.model}: warning: {w}", file=sys.stderr)
    print(f"{args.model}: ok ({model.dof} joints, {len(model.validate())} warnings)")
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
