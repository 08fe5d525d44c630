"""Closed-loop simulation of the assist-as-needed system (Figure 2) and its results.

:func:`simulate` runs a :class:`~aanexo.scenario.Scenario` — its controller (trajectory,
sliding-mode law, sEMG effort and fuzzy system) and plant (the uncertain model, disturbances,
optional human torque) assembled by :func:`aanexo.assemble.build` — in the Rust closed loop,
and returns a :class:`Result` with the time series, the metrics, and ways to save and plot them.
"""

from __future__ import annotations

import json
import math
import sys
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from aanexo import _core
from aanexo._files import write_csv
from aanexo.assemble import build, muscle_effort
from aanexo.emg.pipeline import EffortTrace
from aanexo.laws import LawError
from aanexo.scenario import Scenario

ASSIST_NO_EMG = _core.ASSIST_NO_EMG
ASSIST_CALIBRATING = _core.ASSIST_CALIBRATING
ASSIST_EMG_FAULT = _core.ASSIST_EMG_FAULT
ASSIST_FIS_FLAG = _core.ASSIST_FIS_FLAG

BAND_RAD = 0.05  # the paper's error bound, ±5e-2 rad
CHATTER_HZ = 10.0  # torque content above this is counted as chattering


#: N·m: a joint whose estimated external torque has a smaller RMS counts as not driven by the
#: person (on simulated RMD-X8 motors the observer reads about 0.03 N·m on joints at rest: the
#: currents' rounding and the motors' own friction).
OBSERVER_FLOOR = 0.1


@dataclass(kw_only=True)
class Result:
    """One run: arrays per control tick (``t``, ``q``, ``qd``, ``q_d``, ``qd_d``, ``e``, ``tau``
    of shape ``(ticks, dof)``; ``alpha``, ``lam``, ``flags``, ``emg_quality``, ``calibrating`` of
    shape ``(ticks,)``) and per sEMG sample (``emg_t``, ``emg_raw``, ``emg_filtered``).

    ``flags`` says why a tick used full assistance (``ASSIST_*`` bits; 0 = the fuzzy λ was used).
    Built by keyword; a run's log becomes one with :meth:`from_log`.
    """

    scenario: Scenario
    t: np.ndarray
    q: np.ndarray
    qd: np.ndarray
    q_d: np.ndarray
    qd_d: np.ndarray
    tau: np.ndarray
    alpha: np.ndarray
    lam: np.ndarray
    flags: np.ndarray
    emg_quality: np.ndarray
    calibrating: np.ndarray
    fis_flags: np.ndarray
    emg_fs: float
    emg_raw: np.ndarray
    emg_filtered: np.ndarray
    wall_time_s: float
    aan_joint: int = 3
    metrics: dict = field(default_factory=dict)
    #: The rails the recording's format stated (the scenario's ``emg.rails`` take their place).
    emg_rails: tuple[float, float] | None = None
    #: Per adapted joint (columns in the order of ``adapted_joints``, 0-based): λ, the combined
    #: effort α, and why full assistance (``ASSIST_*`` bits) — the bits say which joint and why.
    adapted_joints: list[int] = field(default_factory=list)
    lambdas: np.ndarray | None = None
    alphas: np.ndarray | None = None
    assists: np.ndarray | None = None
    #: The human's torque per tick and joint (zeros without ``[human]``).
    tau_human: np.ndarray | None = None
    #: The momentum observer's external torque per tick and joint (the person's, estimated:
    #: everything the controller's model does not explain).
    tau_ext: np.ndarray | None = None
    #: The law's own signals per tick, by name (``ControlLaw.signals``; logged as ``law_NAME``).
    signals: dict[str, np.ndarray] = field(default_factory=dict)
    #: Times the figures mark, by label (a session's "stop began").
    marks: dict[str, float] = field(default_factory=dict)

    @classmethod
    def from_log(
        cls,
        scenario: Scenario,
        log: Mapping[str, np.ndarray],
        *,
        emg_fs: float,
        emg_raw: np.ndarray,
        wall_time_s: float,
        aan_joint: int,
        adapted_joints: Sequence[int] = (),
        emg_rails: tuple[float, float] | None = None,
        signal_names: Sequence[str] = (),
    ) -> Result:
        """A run from its log, with its metrics computed. ``log`` holds the arrays by the names
        :meth:`aanexo._core.Simulation.log` gives them (``lam``, ``assist`` for ``flags``, …;
        ``lambdas``, ``alphas``, ``assists``, ``tau_human``, ``tau_ext`` and ``signals`` may be
        missing); ``emg_raw`` is channel 0's sEMG at ``emg_fs``; ``signal_names`` name the
        columns of ``signals``."""
        sig = log.get("signals")
        r = cls(
            scenario=scenario,
            t=log["t"],
            q=log["q"],
            qd=log["qd"],
            q_d=log["q_d"],
            qd_d=log["qd_d"],
            tau=log["tau"],
            alpha=log["alpha"],
            lam=log["lam"],
            flags=log["assist"],
            emg_quality=log["emg_quality"],
            calibrating=log["calibrating"],
            fis_flags=log["fis_flags"],
            emg_fs=emg_fs,
            emg_raw=emg_raw,
            emg_filtered=log["emg_filtered"],
            wall_time_s=wall_time_s,
            aan_joint=aan_joint,
            emg_rails=emg_rails,
            adapted_joints=list(adapted_joints),
            lambdas=log.get("lambdas"),
            alphas=log.get("alphas"),
            assists=log.get("assists"),
            tau_human=log.get("tau_human"),
            tau_ext=log.get("tau_ext"),
            signals={k: sig[:, i] for i, k in enumerate(signal_names)} if sig is not None else {},
        )
        r.compute_metrics()
        return r

    @property
    def e(self) -> np.ndarray:
        return self.q - self.q_d

    @property
    def dt(self) -> float:
        """The tick (s; 0 for fewer than two ticks): the most common step between ticks, so a
        session's tick that overran and swallowed deadlines (a longer step) does not count."""
        if len(self.t) < 2:
            return 0.0
        steps, counts = np.unique(np.round(np.diff(self.t), 12), return_counts=True)
        return float(steps[np.argmax(counts)])

    @property
    def duration_s(self) -> float:
        """The time the ticks cover: from the first to one tick after the last (a simulation's
        length; a session's, whatever ticks an overrun swallowed)."""
        return float(self.t[-1] - self.t[0] + self.dt) if len(self.t) else 0.0

    @property
    def emg_t(self) -> np.ndarray:
        return np.arange(len(self.emg_raw)) / self.emg_fs if self.emg_fs else np.zeros(0)

    def effort_trace(self) -> EffortTrace | None:
        """The sEMG pipeline's full trace for this run's sEMG (RMS, β, …), recomputed with the
        scenario's settings — the same numbers the loop used."""
        if not len(self.emg_raw):
            return None
        return muscle_effort(self.scenario, self.emg_fs, self.emg_rails).process(self.emg_raw)

    def compute_metrics(self) -> dict:
        e, tau = self.e, self.tau
        j = self.aan_joint
        dt = self.dt or 1.0
        usable = (self.flags == 0) & np.isfinite(self.alpha)
        m = {
            "error_min": e.min(axis=0).tolist(),
            "error_max": e.max(axis=0).tolist(),
            "error_rms": np.sqrt((e**2).mean(axis=0)).tolist(),
            "torque_min": tau.min(axis=0).tolist(),
            "torque_max": tau.max(axis=0).tolist(),
            "chattering_index": chattering_index(tau, 1.0 / dt).tolist(),
            "in_band_fraction": float(np.mean(np.abs(e[:, j]) <= BAND_RAD)),
            # None for a law without λ.
            **{
                f"lambda_{k}": float(v) if np.isfinite(v) else None
                for k, v in (
                    ("min", self.lam.min()),
                    ("mean", self.lam.mean()),
                    ("max", self.lam.max()),
                )
            },
            "alpha_mean": float(self.alpha[usable].mean()) if usable.any() else None,
            "full_assistance_fraction": float(np.mean(self.flags != 0))
            if self.scenario.aan
            else 1.0,
            "sim_time_s": self.duration_s,
            "wall_time_s": float(self.wall_time_s),
        }
        m.update(self.sharing_metrics())
        m.update(self.movement_metrics())
        self.metrics = m
        return m

    def movement_metrics(self) -> dict:
        """Per joint: the human's torque RMS (the person's effort, N·m; None without one) and
        the movement's smoothness, SPARC and LDLJ (median over the movements; None where the
        joint does not move)."""
        from aanexo.progress.smoothness import smoothness

        n = self.q.shape[1]
        fs = 1.0 / float(self.t[1] - self.t[0]) if len(self.t) > 1 else 1.0
        th = self.tau_human
        rms = (
            np.sqrt(np.mean(th**2, axis=0)).tolist() if th is not None and th.any() else [None] * n
        )
        sp, lj = [], []
        for j in range(n):
            a, b = smoothness(self.q_d[:, j], self.qd_d[:, j], self.qd[:, j], fs)
            sp.append(a if math.isfinite(a) else None)
            lj.append(b if math.isfinite(b) else None)
        return {"human_torque_rms": rms, "sparc": sp, "ldlj": lj}

    def sharing_metrics(self) -> dict:
        """Who did the work, per joint: the exoskeleton's share of the positive work and of the
        torque impulse (exoskeleton + human; 1.0 on a joint the human does not drive, None where
        neither did anything), and the mean assistance level over the adapted joints (λ over its
        full-assistance value; 1.0 without adaptation). In simulation the human's torque is
        known; on the robot it is not measured, and the shares come from the momentum
        observer's estimate (``work_share_source`` says which; "unknown" without either), on the
        joints where it exceeds :data:`OBSERVER_FLOOR`."""
        n = self.q.shape[1]
        dt = self.dt
        if self.tau_human is not None:
            source, th = "simulated", self.tau_human
        elif self.tau_ext is not None and len(self.tau_ext) > 1:
            # τ_ext at tick k estimates the torque applied over the tick before: shift it back.
            source, th = "estimated", np.vstack([self.tau_ext[1:], self.tau_ext[-1:]])
        else:
            source, th = "unknown", np.zeros_like(self.tau)
        known = source != "unknown"
        dq = np.diff(self.q, axis=0)  # the torques are held over a tick: work = τ_k Δq_k exactly
        w_exo = np.clip(self.tau[:-1] * dq, 0, None).sum(axis=0)
        i_exo = np.abs(self.tau).sum(axis=0) * dt
        if th.any():
            w_hum = np.clip(th[:-1] * dq, 0, None).sum(axis=0)
            i_hum = np.abs(th).sum(axis=0) * dt
        else:  # no human torque (the paper's runs): nothing to add up
            w_hum = i_hum = np.zeros(n)

        def share(a, b, human_on) -> list:
            out = []
            for j in range(n):
                if not human_on[j]:
                    out.append(1.0)
                elif a[j] + b[j] > 0:
                    out.append(float(a[j] / (a[j] + b[j])))
                else:
                    out.append(None)
            return out

        if source == "simulated":
            on = np.any(th != 0, axis=0)
        else:  # an estimate is never exactly zero: a joint is driven above the observer's noise
            on = np.sqrt(np.mean(th**2, axis=0)) > OBSERVER_FLOOR
        full = self.scenario.full_lambda(n)
        if self.lambdas is not None and self.lambdas.shape[1]:
            level = float((self.lambdas / full[self.adapted_joints]).mean())
            level = level if math.isfinite(level) else None  # a law without λ
        else:
            level = 1.0
        unknown = [None] * n
        return {
            "exo_positive_work": w_exo.tolist(),
            "human_positive_work": w_hum.tolist() if known else unknown,
            "exo_work_share": share(w_exo, w_hum, on) if known else unknown,
            "exo_impulse_share": share(i_exo, i_hum, on) if known else unknown,
            "work_share_source": source,
            "assistance_mean": level,
            "observer_error": self.observer_error(),
        }

    def observer_error(self) -> list | None:
        """Per joint, the RMS of the observer's estimate against the simulated human torque
        over that torque's RMS (None where the human does not drive the joint, or without both
        torques). ``tau_ext`` at tick k is compared with ``tau_human`` at tick k − 1."""
        if self.tau_human is None or self.tau_ext is None or len(self.t) < 2:
            return None
        est, true = self.tau_ext[1:], self.tau_human[:-1]
        out = []
        for j in range(true.shape[1]):
            rms = float(np.sqrt(np.mean(true[:, j] ** 2)))
            if rms == 0:
                out.append(None)
            else:
                out.append(float(np.sqrt(np.mean((est[:, j] - true[:, j]) ** 2)) / rms))
        return out

    def arrays(self) -> dict[str, np.ndarray]:
        return {
            "t": self.t,
            "q": self.q,
            "qd": self.qd,
            "q_d": self.q_d,
            "qd_d": self.qd_d,
            "e": self.e,
            "tau": self.tau,
            "alpha": self.alpha,
            "lam": self.lam,
            "flags": self.flags,
            "emg_quality": self.emg_quality,
            "calibrating": self.calibrating,
            "fis_flags": self.fis_flags,
            "emg_t": self.emg_t,
            "emg_raw": self.emg_raw,
            "emg_filtered": self.emg_filtered,
            **{
                k: v
                for k, v in (
                    ("adapted_joints", np.asarray(self.adapted_joints, dtype=np.int64)),
                    ("lambdas", self.lambdas),
                    ("alphas", self.alphas),
                    ("assists", self.assists),
                    ("tau_human", self.tau_human),
                    *((f"law_{k}", v) for k, v in self.signals.items()),
                    ("tau_ext", self.tau_ext),
                )
                if v is not None
            },
        }

    def save(self, out_dir: str | Path) -> Path:
        """Write ``NAME.npz`` (every array) and ``NAME.csv`` (per tick), and add the metrics to
        the folder's ``metrics.json`` under ``scenarios.NAME``."""
        d = Path(out_dir)
        d.mkdir(parents=True, exist_ok=True)
        name = self.scenario.name
        np.savez_compressed(d / f"{name}.npz", **self.arrays())
        n = self.q.shape[1]
        cols = {"t": self.t}
        for key in ("q", "qd", "q_d", "e", "tau"):
            arr = getattr(self, key)
            for k in range(n):
                cols[f"{key}{k + 1}"] = arr[:, k]
        cols.update(alpha=self.alpha, lam=self.lam, flags=self.flags, emg_quality=self.emg_quality)
        cols.update({f"law_{k}": v for k, v in self.signals.items()})
        write_csv(d / f"{name}.csv", cols)
        # One metrics.json a folder, {"scenarios": {NAME: {...}}}, as `aanexo reproduce` writes.
        path = d / "metrics.json"
        try:
            table = json.loads(path.read_text()) if path.exists() else {}
        except (OSError, ValueError):
            table = {}
        if not isinstance(table.get("scenarios"), dict):
            table = {"scenarios": {}}
        table["scenarios"][name] = self.metrics or self.compute_metrics()
        path.write_text(json.dumps(table, indent=2))
        return d

    def plot(self, out_dir: str | Path) -> list[Path]:
        """The figures of this run (see :mod:`aanexo.plots`)."""
        from aanexo.plots import plot_result

        return plot_result(self, Path(out_dir))


def chattering_index(tau: np.ndarray, fs: float) -> np.ndarray:
    """Per joint: the RMS (N·m) of the torque above ``CHATTER_HZ`` — what is left after a
    zero-phase 2nd-order Butterworth low-pass at 10 Hz. A smooth command scores ~1e-4 or less;
    sliding-mode chattering (switching at the control rate) scores on the order of the gain.
    The filter is the engine's (``_core.lowpass_zero_phase``: scipy's ``butter`` and
    ``sosfiltfilt`` to round-off, without a second of importing ``scipy.signal``)."""
    if len(tau) < 20 or fs <= 2 * CHATTER_HZ:
        return np.zeros(tau.shape[1])
    low = _core.lowpass_zero_phase(np.asarray(tau, dtype=float), CHATTER_HZ, fs)
    return np.sqrt(((tau - low) ** 2).mean(axis=0))


def simulate(scenario: Scenario | str, progress: Callable[[float], None] | None = None) -> Result:
    """Run a scenario (a :class:`Scenario`, a bundled name or a path). ``progress`` is called
    with the fraction done as the run goes."""
    sc = scenario if isinstance(scenario, Scenario) else Scenario.load(scenario)
    t0 = time.perf_counter()
    b = build(sc)
    sim = b.simulation
    chunk = max(1, sim.ticks // 50)
    while sim.done < sim.ticks:
        try:
            sim.advance(chunk)
        except ValueError as err:  # the law raised, returned NaN or the wrong shape
            raise LawError(f"{sc.source}: {err}") from None
        if progress:
            progress(sim.done / sim.ticks)
    wall = time.perf_counter() - t0
    log = sim.log()
    emg = log.pop("emg", b.emg)  # the person's muscles' sEMG, else the recording replayed
    return Result.from_log(
        sc,
        log,
        emg_fs=b.emg_fs,
        emg_raw=emg[: len(log["emg_filtered"]), 0] if len(emg) else np.zeros(0),
        wall_time_s=wall,
        aan_joint=b.aan_joint,
        adapted_joints=b.controller.adapted_joints,
        emg_rails=b.emg_rails[0] if b.emg_rails else None,
        signal_names=b.controller.signal_names,
    )


def progress_bar(label: str, stream=sys.stderr) -> Callable[[float], None]:
    """A one-line text progress bar for :func:`simulate`."""
    start = time.perf_counter()
    live = hasattr(stream, "isatty") and stream.isatty()

    def show(frac: float) -> None:
        if not live and frac < 1:
            return  # a log file gets the final line only
        n = int(30 * frac)
        el = time.perf_counter() - start
        stream.write(f"\r{label} [{'#' * n}{'.' * (30 - n)}] {100 * frac:5.1f} % {el:6.2f} s")
        if frac >= 1:
            stream.write("\n")
        stream.flush()

    return show
