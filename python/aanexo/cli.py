"""The ``aanexo`` command line.

A user mistake (a bad file, a bad argument) prints one line on stderr and exits with status 2;
nothing else is printed and no traceback is shown.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from aanexo import __version__
from aanexo.model import BUNDLED, ModelError, load_model

MODEL_HELP = f"a .toml or .urdf model file, or a bundled name ({', '.join(BUNDLED)})"


class UsageError(Exception):
    """A mistake in what the user asked for: reported in one line, exit status 2."""


def _model_show(args: argparse.Namespace) -> int:
    print(load_model(args.model).summary())
    return 0


def _model_check(args: argparse.Namespace) -> int:
    model = load_model(args.model)
    for w in model.validate():
        print(f"{args.model}: warning: {w}", file=sys.stderr)
    print(f"{args.model}: ok ({model.dof} joints, {len(model.validate())} warnings)")
    return 0


def _model_export_urdf(args: argparse.Namespace) -> int:
    model = load_model(args.model)
    out = Path(args.output)
    if out.parent and not out.parent.exists():
        out.parent.mkdir(parents=True, exist_ok=True)
    try:
        model.to_urdf(out)
    except OSError as e:
        raise UsageError(f"{out}: cannot write ({e.strerror})") from None
    print(f"wrote {out}")
    return 0


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="aanexo",
        description="Assist-as-needed control of rehabilitation exoskeletons.",
    )
    p.add_argument("--version", action="version", version=f"aanexo {__version__}")
    sub = p.add_subparsers(dest="command", metavar="COMMAND", required=True)

    model = sub.add_parser("model", help="inspect, check and convert robot models")
    msub = model.add_subparsers(dest="action", metavar="ACTION", required=True)
    show = msub.add_parser("show", help="print a model's links, masses, limits and warnings")
    show.add_argument("model", nargs="?", default="paper", metavar="MODEL", help=MODEL_HELP)
    show.set_defaults(func=_model_show)
    check = msub.add_parser("check", help="validate a model file (warnings on stderr)")
    check.add_argument("model", metavar="MODEL", help=MODEL_HELP)
    check.set_defaults(func=_model_check)
    exp = msub.add_parser("export-urdf", help="write a model as URDF")
    exp.add_argument("model", nargs="?", default="paper", metavar="MODEL", help=MODEL_HELP)
    exp.add_argument("-o", "--output", required=True, metavar="FILE", help="URDF file to write")
    exp.set_defaults(func=_model_export_urdf)
    return p


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)  # argparse itself exits 2 on a bad command line
    try:
        return args.func(args)
    except (ModelError, UsageError) as e:
        print(f"aanexo: error: {e}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("aanexo: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
