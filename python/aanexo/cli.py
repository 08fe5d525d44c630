"""The ``aanexo`` command line.

A user mistake (a bad file, a bad argument) prints one line on stderr and exits with status 2;
nothing else is printed and no traceback is shown.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

from aanexo import __version__
from aanexo.errors import AanexoError
from aanexo.fuzzy import flag_messages, load_fis
from aanexo.model import BUNDLED, load_model
from aanexo.tables import read_csv_columns, write_csv

MODEL_HELP = f"a .toml or .urdf model file, or a bundled name ({', '.join(BUNDLED)})"
FIS_HELP = "a MATLAB .fis file, or 'paper' (the paper's system, SPEC §6)"


class UsageError(AanexoError):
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
    out = _output_path(args.output)
    try:
        model.to_urdf(out)
    except OSError as e:
        raise UsageError(f"{out}: cannot write ({e.strerror})") from None
    print(f"wrote {out}")
    return 0


def _output_path(path: str) -> Path:
    out = Path(path)
    out.parent.mkdir(parents=True, exist_ok=True)
    if out.is_dir():
        raise UsageError(f"{out}: is a directory, expected a file name")
    return out


def _fis_show(args: argparse.Namespace) -> int:
    print(load_fis(args.fis).describe())
    return 0


def _fis_eval(args: argparse.Namespace) -> int:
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
    write_csv(_output_path(args.output), out)
    flagged = int(np.count_nonzero(words))
    if flagged:
        print(
            f"aanexo: warning: {flagged} of {len(words)} rows flagged (see column 'flags')",
            file=sys.stderr,
        )
    print(f"wrote {args.output} ({len(words)} rows)")
    return 0


def _fis_surface(args: argparse.Namespace) -> int:
    from aanexo.plots import plot_surface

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
    out = _output_path(args.output)
    plot_surface(
        fis, out, i=i, j=j, output=args.output_index, n=args.points, xlim=args.xlim, ylim=args.ylim
    )
    print(f"wrote {out}")
    return 0


def _emg_source(spec: str, channel, fs, duration: float, seed: int):
    from aanexo.emg import load, synthetic

    if spec.startswith("synthetic:"):
        try:
            subject = int(spec.split(":", 1)[1])
        except ValueError:
            raise UsageError(f"{spec}: expected synthetic:N with N = 1..4") from None
        try:
            return synthetic(subject, duration, fs=fs or 2000.0, seed=seed)
        except ValueError as e:
            raise UsageError(f"{spec}: {e}") from None
    return load(spec, channel=channel, fs=fs)


def _emg_stream(args: argparse.Namespace) -> int:
    import signal
    import threading

    from aanexo.emg.lsl import StreamFault, play

    faults = [StreamFault.parse(f) for f in args.fault]
    rec = _emg_source(args.source, None, args.fs, args.duration, args.seed)
    if args.channel is not None:
        rec = rec.channel(args.channel)
    stop = threading.Event()
    signal.signal(signal.SIGTERM, lambda *_: stop.set())
    print(
        f"streaming {rec.samples.shape[1]} channel(s) of {args.source} at {rec.fs:g} Hz as "
        f"LSL '{args.name}' (type {args.type}){', looping' if args.loop else ''}; Ctrl-C stops",
        flush=True,
    )
    try:
        n = play(
            rec.samples,
            rec.fs,
            args.name,
            args.type,
            args.chunk_ms,
            args.loop,
            faults,
            rec.channels,
            stop,
            rails=rec.rails,
        )
    except KeyboardInterrupt:
        stop.set()
        n = None
    print("stopped" if n is None else f"sent {n} samples", flush=True)
    return 0


def _emg_effort(args: argparse.Namespace) -> int:
    from aanexo.emg import NO_REFERENCE, MuscleEffort, describe_quality

    rec = _emg_source(args.source, args.channel, args.fs, args.duration, args.seed)
    if rec.samples.shape[1] > 1:
        print(f"{len(rec.channels)} channels; using '{rec.channels[0]}' (choose with --channel)")
    name, unit = rec.channels[0], rec.units[0]
    try:
        est = MuscleEffort(
            rec.fs,
            band=tuple(args.band),
            window_s=args.window_s,
            calibration_s=args.calibration_s,
            rails=args.rails,
        )
    except ValueError as e:
        raise UsageError(str(e)) from None
    trace = est.process(rec.samples[:, 0], rec.timestamps, zero_phase=args.zero_phase)
    out = _output_path(args.output)
    write_csv(
        out,
        {
            "t": rec.t,
            "raw": trace.raw,
            "filtered": trace.filtered,
            "rms": trace.rms,
            "beta": trace.beta,
            "alpha": trace.alpha,
            "calibrating": trace.calibrating.astype(int),
            "quality": trace.quality,
        },
    )
    usable = trace.usable
    a = trace.alpha[usable]
    summary = (
        f"mean effort {100 * a.mean():.1f} % (usable samples)" if a.size else "no usable samples"
    )
    print(
        f"wrote {out}: '{name}', {rec.duration:.1f} s at {rec.fs:g} Hz; {summary}; "
        f"final beta {trace.beta[-1]:.4g} {unit}".rstrip()
    )
    # The first window has no reference yet by design; warn about real faults only.
    bad = (trace.quality & ~np.uint32(NO_REFERENCE)) != 0
    if bad.any():
        words = np.bitwise_or.reduce(trace.quality[bad])
        print(
            f"aanexo: warning: {100 * bad.mean():.1f} % of samples flagged: "
            f"{'; '.join(describe_quality(words))}",
            file=sys.stderr,
        )
    if args.plot:
        from aanexo.plots import plot_effort

        plot_effort(
            trace, _output_path(args.plot), title=f"{name}: adaptive muscle effort", unit=unit
        )
        print(f"wrote {args.plot}")
    return 0


def _simulate(args: argparse.Namespace) -> int:
    from aanexo.scenario import Scenario

    save_run(Scenario.load(args.scenario), Path(args.out), args.quiet, args.no_plots)
    return 0


def save_run(sc, out: Path, quiet: bool = False, no_plots: bool = False):
    """Simulate a scenario, write its results (and figures) into ``out``, say what came out."""
    from aanexo.sim import progress_bar, simulate

    r = simulate(sc, progress=None if quiet else progress_bar(sc.name))
    r.save(out)
    if not no_plots:
        r.plot(out)
    m = r.metrics
    j = r.aan_joint
    print(
        f"{sc.name}: {m['sim_time_s']:.1f} s simulated in {m['wall_time_s']:.2f} s; "
        f"e{j + 1} in [{m['error_min'][j]:.3g}, {m['error_max'][j]:.3g}] rad, "
        f"tau{j + 1} in [{m['torque_min'][j]:.3g}, {m['torque_max'][j]:.3g}] N·m, "
        f"lambda mean {m['lambda_mean']:.2f}; wrote {out}/"
    )
    return r


def _reproduce(args: argparse.Namespace) -> int:
    from aanexo.report import reproduce

    if args.robustness_runs < 0:
        raise UsageError(f"--robustness-runs: expected 0 or more, got {args.robustness_runs}")
    path = reproduce(args.out, progress=not args.quiet, robustness_runs=args.robustness_runs)
    print(f"wrote {path} (metrics.json, figures/ and runs/ beside it)")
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

    fis = sub.add_parser("fis", help="inspect and evaluate fuzzy systems (MATLAB .fis)")
    fsub = fis.add_subparsers(dest="action", metavar="ACTION", required=True)
    show = fsub.add_parser("show", help="print a fuzzy system: methods, variables, rules")
    show.add_argument("fis", metavar="FIS", help=FIS_HELP)
    show.set_defaults(func=_fis_show)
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
    ev.set_defaults(func=_fis_eval)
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
    surf.set_defaults(func=_fis_surface)

    emg = sub.add_parser("emg", help="muscle effort from sEMG recordings; LSL streams")
    esub = emg.add_subparsers(dest="action", metavar="ACTION", required=True)
    st = esub.add_parser(
        "stream",
        help="play a recording or synthetic:N as a live LSL stream (demos, tests, lab checks)",
        description="An LSL outlet that plays SOURCE (any recording emg.load reads, or "
        "synthetic:N) in real time, a chunk every --chunk-ms, with faults on request: "
        "gap@T:S drops S seconds of samples, pause@T:S stops sending for S seconds and then "
        "catches up, nan@T:S and flat@T:S corrupt them.",
    )
    st.add_argument("source", metavar="SOURCE", help="FILE or synthetic:N")
    st.add_argument("--name", required=True, help="the LSL stream's name")
    st.add_argument("--type", default="EMG", help="the LSL stream's type (default: EMG)")
    st.add_argument("--chunk-ms", type=float, default=10.0, metavar="MS", help="default: 10")
    st.add_argument("--loop", action="store_true", help="start again at the end")
    st.add_argument("--channel", metavar="C", help="one channel only (index or name)")
    st.add_argument("--fs", type=float, metavar="HZ", help="rate of a CSV without time column")
    st.add_argument(
        "--duration",
        type=float,
        default=90.0,
        metavar="S",
        help="length of a synthetic recording, s (default: 90)",
    )
    st.add_argument("--seed", type=int, default=0, help="seed of a synthetic recording")
    st.add_argument(
        "--fault",
        action="append",
        default=[],
        metavar="KIND@T:S",
        help="gap, pause, nan or flat from T s for S s (repeatable)",
    )
    st.set_defaults(func=_emg_stream)
    eff = esub.add_parser(
        "effort",
        help="effort alpha from a recording or a synthetic subject (Figure 3)",
        description="Band-pass, RMS, adaptive maximum and effort alpha for one channel. SOURCE is "
        "a recording (.csv, .edf, .bdf, .c3d) or synthetic:N for subject N = 1..4.",
    )
    eff.add_argument("source", metavar="SOURCE", help="FILE or synthetic:N")
    eff.add_argument("-o", "--output", required=True, metavar="OUT.csv", help="CSV to write")
    eff.add_argument("--channel", metavar="C", help="channel index, name or part of it")
    eff.add_argument(
        "--fs",
        type=float,
        metavar="HZ",
        help="sampling rate (needed for a CSV without a time column)",
    )
    eff.add_argument("--plot", metavar="FILE.png", help="also draw the paper's Figure 3")
    eff.add_argument(
        "--band",
        nargs=2,
        type=float,
        default=(20.0, 150.0),
        metavar=("LO", "HI"),
        help="band-pass, Hz (default: 20 150)",
    )
    eff.add_argument(
        "--window-s", type=float, default=0.2, metavar="S", help="RMS window, s (default: 0.2)"
    )
    eff.add_argument(
        "--calibration-s",
        type=float,
        default=10.0,
        metavar="S",
        help="calibration, s (default: 10)",
    )
    eff.add_argument(
        "--rails",
        nargs=2,
        type=float,
        metavar=("LO", "HI"),
        help="ADC rails, in the signal's units: samples there are flagged",
    )
    eff.add_argument(
        "--zero-phase",
        action="store_true",
        help="offline: remove the mean and filter forwards and backwards",
    )
    eff.add_argument(
        "--duration",
        type=float,
        default=90.0,
        metavar="S",
        help="length of a synthetic recording, s (default: 90)",
    )
    eff.add_argument("--seed", type=int, default=0, help="seed of a synthetic recording")
    eff.set_defaults(func=_emg_effort)

    simp = sub.add_parser(
        "simulate",
        help="run one closed-loop scenario",
        description="Run a scenario (a .toml file or a bundled name: paper-smc, paper-aan-s1 ... "
        "paper-aan-s4) and write NAME.npz (every array), NAME.csv (per tick), the figures, and "
        "its metrics into DIR/metrics.json.",
    )
    simp.add_argument("scenario", metavar="SCENARIO", help="a scenario .toml or a bundled name")
    simp.add_argument("--out", required=True, metavar="DIR", help="folder for the results")
    simp.add_argument("--no-plots", action="store_true", help="skip the figures")
    simp.add_argument("-q", "--quiet", action="store_true", help="no progress bar")
    simp.set_defaults(func=_simulate)
    rep = sub.add_parser(
        "reproduce",
        help="run every paper scenario; write report.md, metrics.json, figures/",
    )
    rep.add_argument("--out", default="results", metavar="DIR", help="folder (default: results)")
    rep.add_argument("-q", "--quiet", action="store_true", help="no progress bars")
    rep.add_argument(
        "--robustness-runs",
        type=int,
        default=1000,
        metavar="N",
        help="random plants for the robustness section (default: 1000; 0 leaves it out)",
    )
    rep.set_defaults(func=_reproduce)
    from aanexo.runtime.commands import register
    from aanexo.study.commands import register as register_study

    register(sub)
    register_study(sub)
    __import__("aanexo.identify.commands").identify.commands.register(sub)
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
