"""``aanexo emg``: muscle effort from a recording; a recording played as a live LSL stream."""

from __future__ import annotations

import argparse
import sys

import numpy as np

from aanexo.commands._common import UsageError, output_path
from aanexo.emg import NO_REFERENCE, MuscleEffort, describe_quality, load, synthetic
from aanexo.tables import write_csv


def _source(spec: str, channel, fs, duration: float, seed: int):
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


def stream(args: argparse.Namespace) -> int:
    # The LSL outlet and its thread load only for emg stream: aanexo --help stays fast.
    import signal
    import threading

    from aanexo.emg.lsl import StreamFault, play

    faults = [StreamFault.parse(f) for f in args.fault]
    rec = _source(args.source, None, args.fs, args.duration, args.seed)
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


def effort(args: argparse.Namespace) -> int:
    rec = _source(args.source, args.channel, args.fs, args.duration, args.seed)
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
    out = output_path(args.output)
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
        from aanexo.plots import plot_effort  # matplotlib loads only for a figure

        plot_effort(
            trace, output_path(args.plot), title=f"{name}: adaptive muscle effort", unit=unit
        )
        print(f"wrote {args.plot}")
    return 0


def register(sub) -> None:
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
    st.set_defaults(func=stream)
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
    eff.set_defaults(func=effort)
