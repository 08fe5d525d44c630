"""``aanexo fis``: show a fuzzy system, evaluate it, plot its control surface."""

from __future__ import annotations

import argparse
import sys

import numpy as np

from aanexo.commands._common import UsageError, output_path
from aanexo.fuzzy import flag_messages, load_fis
from aanexo.tables import read_csv_columns, write_csv

FIS_HELP = "a MATLAB .fis file, or 'paper' (the paper's system, SPEC §6)"


def show(args: argparse.Namespace) -> int:
    print(load_fis(args.fis).describe())
    return 0


def evaluate(args: argparse.Namespace) -> int:
    fis = load_fis(args.fis)
    names = [v.name for v in fis.inputs]
    if args.csv is None:
        if args.output is not None:
            raise UsageError("-o/--output goes with --csv IN.csv")
        if len(args.values) != len(names):
            raise UsageError(
                f"expected {len(names)} values ({', '.join(names)}), got {len(args.values)}"
            )
        y, word = fis.evaluate(args.values, flags=True)
        for msg in flag_messages(word, args.values, fis):
            print(f"aanexo: warning: {msg}", file=sys.stderr)
        for v, val in zip(fis.outputs, y, strict=True):
            print(f"{v.name} = {val:.10g}")
        return 0
    if args.values:
        raise UsageError("give either input values or --csv IN.csv, not both")
    if args.output is None:
        raise UsageError("--csv needs -o/--output OUT.csv")
    cols = read_csv_columns(args.csv, names)
    x = np.column_stack([cols[n] for n in names])
    y, words = fis.evaluate(x, flags=True)
    out = {n: cols[n] for n in names}
    out.update({v.name: y[:, k] for k, v in enumerate(fis.outputs)})
    out["flags"] = words
    write_csv(output_path(args.output), out)
    flagged = int(np.count_nonzero(words))
    if flagged:
        print(
            f"aanexo: warning: {flagged} of {len(words)} rows flagged (see column 'flags')",
            file=sys.stderr,
        )
    print(f"wrote {args.output} ({len(words)} rows)")
    return 0


def surface(args: argparse.Namespace) -> int:
    from aanexo.plots import plot_surface  # matplotlib loads only for a figure

    fis = load_fis(args.fis)
    if fis.n_inputs < 2:
        raise UsageError(f"{args.fis}: a surface needs two inputs, the system has {fis.n_inputs}")
    i, j = args.inputs
    for k in (i, j):
        if not 0 <= k < fis.n_inputs:
            raise UsageError(f"--inputs: {k} is not an input index (0..{fis.n_inputs - 1})")
    if i == j:
        raise UsageError("--inputs: need two different inputs")
    if not 0 <= args.output_index < fis.n_outputs:
        raise UsageError(f"--output-index: must be in 0..{fis.n_outputs - 1}")
    out = output_path(args.output)
    plot_surface(
        fis, out, i=i, j=j, output=args.output_index, n=args.points, xlim=args.xlim, ylim=args.ylim
    )
    print(f"wrote {out}")
    return 0


def register(sub) -> None:
    fis = sub.add_parser("fis", help="inspect and evaluate fuzzy systems (MATLAB .fis)")
    fsub = fis.add_subparsers(dest="action", metavar="ACTION", required=True)
    show_p = fsub.add_parser("show", help="print a fuzzy system: methods, variables, rules")
    show_p.add_argument("fis", metavar="FIS", help=FIS_HELP)
    show_p.set_defaults(func=show)
    ev = fsub.add_parser(
        "eval",
        help="evaluate at given input values, or every row of a CSV file",
        description="Evaluate a fuzzy system. Values are in input order; a CSV needs a header "
        "with a column per input name, and the output CSV adds a column per output and 'flags' "
        "(1 = input out of range, 2 = no rule fired).",
    )
    ev.add_argument("fis", metavar="FIS", help=FIS_HELP)
    ev.add_argument("values", nargs="*", type=float, metavar="V", help="one value per input")
    ev.add_argument("--csv", metavar="IN.csv", help="evaluate every row of this CSV file")
    ev.add_argument("-o", "--output", metavar="OUT.csv", help="CSV file to write (with --csv)")
    ev.set_defaults(func=evaluate)
    surf = fsub.add_parser(
        "surface", help="plot the control surface and membership functions (Figures 4-5)"
    )
    surf.add_argument("fis", metavar="FIS", help=FIS_HELP)
    surf.add_argument("-o", "--output", required=True, metavar="FILE", help="image to write (.png)")
    surf.add_argument(
        "--inputs",
        nargs=2,
        type=int,
        default=(0, 1),
        metavar=("I", "J"),
        help="the two inputs to vary (default: 0 1)",
    )
    surf.add_argument(
        "--output-index", type=int, default=0, metavar="K", help="which output to plot (default: 0)"
    )
    surf.add_argument(
        "--points", type=int, default=101, metavar="N", help="grid points per axis (default: 101)"
    )
    surf.add_argument(
        "--xlim",
        nargs=2,
        type=float,
        metavar=("LO", "HI"),
        help="range of input I (default: its full range)",
    )
    surf.add_argument(
        "--ylim",
        nargs=2,
        type=float,
        metavar=("LO", "HI"),
        help="range of input J (default: its full range)",
    )
    surf.set_defaults(func=surface)
