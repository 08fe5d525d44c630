"""The ``aanexo`` command line.

Each command group registers its own commands (:mod:`aanexo.commands`); this module only builds
the parser and runs the command asked for. A user mistake (a bad file, a bad argument: an
:class:`~aanexo.errors.AanexoError`) prints one line on stderr and exits with status 2; nothing
else is printed and no traceback is shown.
"""

from __future__ import annotations

import argparse
import sys

from aanexo import __version__
from aanexo.commands import (
    emg,
    fis,
    identify,
    model,
    reproduce,
    runtime,
    simulate,
    study,
    subject,
)
from aanexo.errors import AanexoError

#: The command groups, in the order ``aanexo --help`` lists them.
GROUPS = (model, fis, emg, simulate, reproduce, runtime, study, identify, subject)


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="aanexo",
        description="Assist-as-needed control of rehabilitation exoskeletons.",
    )
    p.add_argument("--version", action="version", version=f"aanexo {__version__}")
    sub = p.add_subparsers(dest="command", metavar="COMMAND", required=True)
    for group in GROUPS:
        group.register(sub)
    return p


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)  # argparse itself exits 2 on a bad command line
    try:
        return args.func(args)
    except AanexoError as e:
        print(f"aanexo: error: {e}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("aanexo: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
