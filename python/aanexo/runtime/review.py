"""After a session: ``aanexo session report``, ``export`` and ``replay`` from its MCAP log alone.

The log holds every tick, every sEMG sample, every event and the scenario, rig and model text
(:mod:`aanexo.runtime.log`), so a recorded session gives what ``aanexo reproduce`` gives for a
simulation — the same metrics (:meth:`aanexo.sim.Result.compute_metrics`), the paper-style
figures — plus the loop's timing, the supervisor's events and the sEMG quality timeline; its
tables as CSV; and its re-run in simulation on simulated motors, with how far simulation and
reality were apart per joint.
"""

from __future__ import annotations

import csv
import json
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from aanexo import _core
from aanexo._files import write_csv
from aanexo.runtime.errors import SessionError
from aanexo.runtime.exits import STATES
from aanexo.runtime.log import read_log
from aanexo.scenario import Scenario, ScenarioError

#: Ticks before this state number are the control law's (enable, run), not the stop's.
STOPPING = STATES["stopping"]
QUALITY_BITS = {
    "non-finite": _core.EMG_NONFINITE,
    "flat": _core.EMG_FLAT,
    "clipped": _core.EMG_CLIPPED,
    "gap": _core.EMG_GAP,
    "settling": _core.EMG_SETTLING,
    "no reference": _core.EMG_NO_REFERENCE,
}


@dataclass
class Recorded:
    """A session read back: per-tick columns, the sEMG samples, the events and the texts."""

    path: Path
    scenario: Scenario
    rig_text: str
    model_text: str
    meta: dict
    ticks: dict[str, np.ndarray]
    emg: np.ndarray
    emg_times: np.ndarray
    emg_stamps: np.ndarray
    events: list[dict]
    complete: bool
    n: int = field(default=0)

    def joint(self, name: str) -> np.ndarray:
        """A per-joint column as an array ``(ticks, n)``: ``q``, ``q_d``, ``tau``, ..."""
        return np.column_stack([self.ticks[f"{name}{j + 1}"] for j in range(self.n)])


def load(path: str | Path) -> Recorded:
    p = Path(path)
    if not p.is_file():
        raise SessionError(f"{p}: no such session log")
    try:
        log = read_log(p)
    except Exception as e:  # noqa: BLE001 - the mcap reader's errors: one line
        raise SessionError(f"{p}: not a readable MCAP session log ({e})") from None
    rows = log["topics"].get("/tick", [])
    att = log["attachments"]
    if not rows or "scenario.toml" not in att:
        raise SessionError(f"{p}: not an aanexo session log (no /tick messages or scenario)")
    try:
        sc = Scenario.from_text(att["scenario.toml"], source=f"{p}:scenario.toml")
    except ScenarioError as e:
        raise SessionError(str(e)) from None
    names = list(rows[0])
    ticks = {k: np.array([np.nan if r[k] is None else r[k] for r in rows], float) for k in names}
    emg = log["topics"].get("/emg", [])

    def cat(key):
        # Samples are values, or rows of one value per channel; null is NaN.
        parts = [np.array(m[key], dtype=float) for m in emg if len(m[key])]
        return np.concatenate(parts) if parts else np.zeros(0)

    n = sum(1 for k in names if k.startswith("q_d") and k[3:].isdigit())
    return Recorded(
        p,
        sc,
        att.get("rig.toml", ""),
        att.get("model.toml", ""),
        log["metadata"].get("session", {}),
        ticks,
        cat("samples"),
        cat("times"),
        cat("stamps"),
        log["topics"].get("/events", []),
        log["complete"],
        n,
    )


def metadata(path: str | Path) -> dict:
    """A session log's ``session`` metadata alone (versions, rate, the subject's id, the start
    time: what :class:`SessionLog` writes first), without reading its ticks: for a command that
    checks many logs before it reads them. ``{}`` for a log without one."""
    from mcap.records import Metadata
    from mcap.stream_reader import StreamReader

    p = Path(path)
    if not p.is_file():
        raise SessionError(f"{p}: no such session log")
    try:
        with open(p, "rb") as f:
            for rec in StreamReader(f, skip_magic=False, emit_chunks=True).records:
                if isinstance(rec, Metadata) and rec.name == "session":
                    return dict(rec.metadata)
    except Exception as e:  # noqa: BLE001 - the mcap reader's errors: one line
        raise SessionError(f"{p}: not a readable MCAP session log ({e})") from None
    return {}


def to_result(rec: Recorded, whole: bool = False):
    """The tracking part of the session (enable and run) as a :class:`aanexo.sim.Result`, so it
    gets the simulation's metrics and figures; ``whole``: every tick, the stop's too (the
    report's figures)."""
    return tracking_result(rec.scenario, rec.ticks, rec.emg, rec.emg_times, emg_fs(rec), whole)


def emg_fs(rec: Recorded) -> float:
    """The session's sEMG rate (Hz); 0 for a session without sEMG."""
    return float(rec.meta.get("emg_fs", "0") or 0)


def stop_began(ticks: dict[str, np.ndarray]) -> float | None:
    """When the session's stop began (the first tick of the stop), or None for a log without one
    (a log cut short before it)."""
    stopping = ticks["state"] >= STOPPING
    return float(ticks["t"][np.argmax(stopping)]) if stopping.any() else None


def tracking_result(
    scenario: Scenario,
    ticks: dict[str, np.ndarray],
    emg: np.ndarray | None = None,
    emg_times: np.ndarray | None = None,
    emg_fs: float = 0.0,
    whole: bool = False,
):
    """The tracking part (enable and run) of the runtime's per-tick columns — a session's log,
    or :func:`aanexo.runtime.lockstep.lockstep`'s — as a :class:`aanexo.sim.Result`, with the
    simulation's metrics. ``emg`` (samples, one column a channel) at ``emg_times``: what of it
    falls within the tracking becomes the Result's sEMG (none by default). ``whole``: every
    tick instead, the stop's too, with the stop's start marked for the figures
    (``Result.marks``)."""
    from aanexo.sim import Result

    n = sum(1 for k in ticks if k.startswith("q_d") and k[3:].isdigit())
    run = np.ones(len(ticks["t"]), bool) if whole else ticks["state"] < STOPPING

    def col(name: str) -> np.ndarray:
        return np.column_stack([ticks[f"{name}{j + 1}"] for j in range(n)])

    t = ticks["t"][run]
    emg = np.zeros(0) if emg is None else emg
    emg_times = np.zeros(len(emg)) if emg_times is None else emg_times
    keep = emg_times <= (t[-1] if len(t) else 0)
    first = emg[keep] if emg.ndim == 1 else emg[keep, 0]  # channel 0's samples
    adapted = sorted(
        (int(k[len("lambda_j") :]) - 1 for k in ticks if k.startswith("lambda_j")),
        key=lambda j: list(ticks).index(f"lambda_j{j + 1}"),
    )

    def per_unit(name: str) -> np.ndarray:
        cols = [ticks[f"{name}_j{j + 1}"][run] for j in adapted]
        return np.column_stack(cols) if cols else np.zeros((int(run.sum()), 0))

    log = {
        "t": t,
        **{k: col(k)[run] for k in ("q", "qd", "q_d", "qd_d", "tau")},
        "alpha": ticks["alpha"][run],
        "lam": ticks["lambda"][run],
        "assist": ticks["assist"][run].astype(np.uint32),
        "emg_quality": ticks["emg_quality"][run].astype(np.uint32),
        "calibrating": ticks["calibrating"][run].astype(bool),
        "fis_flags": ticks["fis_flags"][run].astype(np.uint32),
        "emg_filtered": np.zeros(int(keep.sum())),
        "lambdas": per_unit("lambda"),
        "alphas": per_unit("alpha"),
        "assists": per_unit("assist").astype(np.uint32),
    }  # no tau_human: a session does not measure the human's torque; the observer estimates it
    if "tau_ext1" in ticks:
        log["tau_ext"] = col("tau_ext")[run]
    r = Result.from_log(
        scenario,
        log,
        emg_fs=emg_fs,
        emg_raw=first,
        wall_time_s=float(t[-1] - t[0]) if len(t) > 1 else 0.0,
        aan_joint=scenario.lead_joint(n),
        adapted_joints=adapted,
    )
    stop = stop_began(ticks)
    if whole and stop is not None:
        r.marks["stop began"] = stop
    return r


def period_s(rec: Recorded) -> float:
    """The session's tick (s), from its rate."""
    return 1.0 / float(rec.meta.get("rate_hz", "250"))


def duration_s(rec: Recorded) -> float:
    """How long the session lasted, the stop included: from its first tick to one tick after its
    last, as its summary says it."""
    t = rec.ticks["t"]
    return float(t[-1] - t[0] + period_s(rec))


def timing(rec: Recorded) -> dict:
    """The loop's timing: percentiles, ticks, missed deadlines (the one count the report's text
    and its figure give), late replies."""
    from aanexo.runtime.summary import percentiles

    tk = rec.ticks
    nominal = 1e6 * period_s(rec)
    out = {
        "period_us": percentiles(np.abs(tk["period_us"][1:] - nominal)),
        "wake_us": percentiles(tk["wake_us"]),
        "compute_us": percentiles(tk["compute_us"]),
    }
    out["ticks"] = int(len(tk["t"]))
    # Missed deadlines: ticks that overran, and the ticks an overrun swallowed (gaps in the
    # schedule's times), as the session's summary counts them.
    gaps = np.round(np.diff(tk["t"]) / (nominal * 1e-6)).astype(int) - 1
    out["misses"] = int(tk["miss"].sum() + gaps[gaps > 0].sum())
    out["late_replies"] = int(tk["late_replies"].sum())
    return out


def _figures(rec: Recorded, whole, tm: dict, fig_dir: Path) -> list[Path]:
    """The figures of the whole session, the stop included and its start marked: the
    simulation's (``whole``: :func:`to_result` of every tick), the observer's τ_ext, the
    timing (``tm``: :func:`timing`), and the supervisor's state with the sEMG quality flags
    (left out of a session without sEMG)."""
    from aanexo.plots import mark, plot_tau_ext, plt, save_figure

    fig_dir.mkdir(parents=True, exist_ok=True)
    paths = list(whole.plot(fig_dir))
    tk = rec.ticks
    if whole.tau_ext is not None:
        p = fig_dir / "tau_ext.png"
        plot_tau_ext(whole, p)
        paths.append(p)
    fig, ax = plt.subplots(1, 2, figsize=(10, 3.4))
    nominal = 1e6 * period_s(rec)
    ax[0].hist(tk["period_us"][1:] - nominal, bins=80, color="C0", log=True)
    ax[0].set_xlabel("period minus nominal (µs)")
    ax[0].set_ylabel("ticks")
    ax[0].set_title(f"period jitter, {tm['misses']} missed deadlines")
    ax[1].hist(tk["compute_us"], bins=80, color="C1", log=True)
    ax[1].set_xlabel("loop time per tick (µs)")
    ax[1].set_title("the loop's own time")
    fig.tight_layout()
    p = fig_dir / "timing.png"
    save_figure(fig, p)
    paths.append(p)
    emg = emg_fs(rec) > 0
    fig, axes = plt.subplots(1 + emg, 1, figsize=(10, 2.2 + 1.8 * emg), sharex=True, squeeze=False)
    t = tk["t"]
    if emg:
        q = tk["emg_quality"].astype(int)
        for k, (name, bit) in enumerate(QUALITY_BITS.items()):
            on = (q & bit) != 0
            axes[0, 0].fill_between(t, k, k + 0.8, where=on, step="post", color=f"C{k}", label=name)
        axes[0, 0].set_yticks(np.arange(len(QUALITY_BITS)) + 0.4, list(QUALITY_BITS))
        axes[0, 0].set_title("sEMG quality flags (full assistance while any is set)")
    ax = axes[-1, 0]
    ax.step(t, tk["state"], where="post", color="k")
    ax.set_yticks(list(STATES.values()), list(STATES))
    ax.set_xlabel("session time (s)")
    ax.set_title("supervisor state")
    fig.tight_layout()
    mark(fig, whole.marks)
    p = fig_dir / ("quality_and_state.png" if emg else "state.png")
    save_figure(fig, p)
    paths.append(p)
    return paths


def report(path: str | Path, out: str | Path) -> Path:
    """``report.md``, ``metrics.json`` and ``figures/`` for a recorded session."""
    rec = load(path)
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    result = to_result(rec)
    whole = to_result(rec, whole=True)
    tm = timing(rec)
    figs = _figures(rec, whole, tm, out / "figures")
    m = dict(result.metrics)
    duration = duration_s(rec)
    m["wall_time_s"] = duration
    metrics = {
        "session": {
            "duration_s": duration,
            "metrics": m,
            "timing": tm,
            "events": rec.events,
            "complete_log": rec.complete,
            "meta": rec.meta,
        }
    }
    (out / "metrics.json").write_text(json.dumps(metrics, indent=2, default=float))
    j = result.aan_joint
    stop = whole.marks.get("stop began")
    lines = [
        f"# Session {rec.meta.get('scenario', '')} — {rec.meta.get('started', '')}",
        "",
        f"Log `{rec.path}` ({'complete' if rec.complete else 'cut short: the writer stopped'}"
        f"), aanexo {rec.meta.get('aanexo', '?')}, rig `{rec.meta.get('rig', '')}`, "
        f"{rec.meta.get('motors', '')} motors at {rec.meta.get('rate_hz', '?')} Hz, sEMG "
        f"`{rec.meta.get('emg', '')}`.",
        "",
        *models_lines(rec.meta),
        f"{duration:.2f} s: tracking (the lead-in and the run) {m['sim_time_s']:.2f} s, "
        + ("no stop in the log." if stop is None else f"the stop began at {stop:.2f} s."),
        "",
        "## Tracking (the lead-in and the run)",
        "",
        "| joint | error min / max (rad) | error RMS (rad) | torque min / max (N·m) |",
        "| --- | --- | --- | --- |",
    ]
    for k in range(rec.n):
        lines.append(
            f"| {k + 1} | {m['error_min'][k]:.4g} / {m['error_max'][k]:.4g} | "
            f"{m['error_rms'][k]:.3g} | {m['torque_min'][k]:.3g} / {m['torque_max'][k]:.3g} |"
        )
    alpha = "—" if m["alpha_mean"] is None else f"{100 * m['alpha_mean']:.0f} %"
    lam = (
        "no λ (its law has none)"
        if m["lambda_mean"] is None
        else f"λ min / mean / max {m['lambda_min']:.2f} / {m['lambda_mean']:.2f} / "
        f"{m['lambda_max']:.2f}"
    )
    lines += [
        "",
        f"Joint {j + 1}: {100 * m['in_band_fraction']:.1f} % of ticks within ±0.05 rad; {lam}; "
        f"mean effort {alpha}; full assistance {100 * m['full_assistance_fraction']:.1f} % of "
        "ticks.",
        "",
        "## Timing",
        "",
        f"{tm['ticks']} ticks, {tm['misses']} missed deadlines, {tm['late_replies']} late replies.",
        "",
        "| µs | p50 | p99 | p99.9 | max |",
        "| --- | --- | --- | --- | --- |",
    ]
    for key, label in (
        ("period_us", "period jitter"),
        ("wake_us", "wake-up"),
        ("compute_us", "loop per tick"),
    ):
        d = tm[key]
        lines.append(
            f"| {label} | {d['p50']:.0f} | {d['p99']:.0f} | {d['p99.9']:.0f} | {d['max']:.0f} |"
        )
    lines += ["", "## Events", "", "| t (s) | kind | what |", "| --- | --- | --- |"]
    for ev in rec.events:
        lines.append(f"| {ev['t']:.3f} | {ev['kind']} | {ev['text'].replace('|', '/')} |")
    lines += ["", "## Figures", ""]
    for p in figs:
        lines += [f"![{p.stem}](figures/{p.name})", ""]
    (out / "report.md").write_text("\n".join(lines))
    return out / "report.md"


def models_lines(meta: dict) -> list[str]:
    """The controller's model and (simulated motors) the plant, as the log's metadata names them
    (nothing for a log from before they were recorded)."""
    named = [
        f"{label}: {meta[key]}"
        for key, label in (
            ("model", "controller's model"),
            ("plant", "plant (the simulated motors')"),
        )
        if meta.get(key)
    ]
    return ["; ".join(named) + ".", ""] if named else []


def tables(rec: Recorded) -> dict[str, dict[str, np.ndarray | list]]:
    """The session's tables, column by column: ``ticks`` (every tick, every logged column),
    ``emg`` (every sample: session time, LSL stamp or NaN, value) and ``events``."""
    stamps = (
        rec.emg_stamps if len(rec.emg_stamps) == len(rec.emg) else np.full(len(rec.emg), np.nan)
    )
    return {
        "ticks": dict(rec.ticks),
        "emg": {
            "t": rec.emg_times,
            "lsl_stamp": stamps,
            **(
                {"sample": rec.emg}
                if rec.emg.ndim == 1
                else {f"sample_{k + 1}": rec.emg[:, k] for k in range(rec.emg.shape[1])}
            ),
        },
        "events": {
            "t": [float(ev["t"]) for ev in rec.events],
            "kind": [str(ev["kind"]) for ev in rec.events],
            "text": [str(ev["text"]) for ev in rec.events],
        },
    }


def export(path: str | Path, out: str | Path, fmt: str = "csv") -> list[Path]:
    """``ticks``, ``emg`` and ``events`` as CSV files or Parquet files (``fmt``)."""
    rec = load(path)
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    paths = []
    for name, cols in tables(rec).items():
        p = out / f"{name}.{fmt}"
        if fmt == "parquet":
            import pyarrow as pa
            import pyarrow.parquet as pq

            pq.write_table(pa.table({k: np.asarray(v) for k, v in cols.items()}), p)
        elif name == "events":
            with open(p, "w", newline="") as f:
                w = csv.writer(f)
                w.writerow(list(cols))
                w.writerows(zip(*cols.values(), strict=True))
        else:
            write_csv(p, cols)
        paths.append(p)
    return paths


def replay(path: str | Path) -> dict:
    """Re-run the session in simulation from its log alone — its scenario, rig, start pose and
    sEMG samples, on simulated motors in lock-step at its rate — and say per joint how far
    simulation and reality were apart over the tracking."""
    from aanexo.runtime.lockstep import lockstep
    from aanexo.runtime.prepare import prepare
    from aanexo.runtime.rig import Rig

    rec = load(path)
    rig = Rig.from_text(rec.rig_text, source=f"{rec.path}:rig.toml")
    rate = float(rec.meta.get("rate_hz", rig.runtime["rate_hz"]))
    duration = float(rec.meta.get("duration_s", rec.scenario.duration))
    prep = prepare(rec.scenario, rig, rate=rate, duration=duration)
    if len(rec.emg):
        # The logged samples from session time 0 on, as the loop received them.
        logged = rec.emg[rec.emg_times >= -1e-9]
        prep.built.emg = logged if logged.ndim == 2 else logged[:, None]
    q0 = rec.joint("q")[0]
    sim = lockstep(prep, q0=q0)
    run = rec.ticks["state"] < STOPPING
    k = min(int(run.sum()), int((sim["state"] < STOPPING).sum()))
    real = rec.joint("q")[run][:k]
    simulated = np.column_stack([sim[f"q{j + 1}"] for j in range(rec.n)])[:k]
    diff = real - simulated
    return {
        "ticks": k,
        "max_abs_rad": np.abs(diff).max(axis=0).tolist(),
        "rms_rad": np.sqrt((diff**2).mean(axis=0)).tolist(),
        "real_error_max_rad": np.abs(real - rec.joint("q_d")[run][:k]).max(axis=0).tolist(),
    }
