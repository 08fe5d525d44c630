"""Closed-loop simulation of the assist-as-needed system (Figure 2) and its results.

:func:`simulate` builds the controller (trajectory, sliding-mode law, sEMG effort and fuzzy
system) and the plant (the uncertain model, disturbances, optional human torque) from a
:class:`~aanexo.scenario.Scenario`, runs the Rust closed loop, and returns a :class:`Result`
with the time series, the metrics, and ways to save and plot them.
"""

from __future__ import annotations

import json
import sys
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from aanexo import _core
from aanexo.emg import MuscleEffort, RecordingError, load, synthetic
from aanexo.emg.pipeline import EffortTrace
from aanexo.fuzzy import load_fis
from aanexo.model import Model, load_model
from aanexo.scenario import Scenario, ScenarioError
from aanexo.trajectory import Trajectory

ASSIST_NO_EMG = _core.ASSIST_NO_EMG
ASSIST_CALIBRATING = _core.ASSIST_CALIBRATING
ASSIST_EMG_FAULT = _core.ASSIST_EMG_FAULT
ASSIST_FIS_FLAG = _core.ASSIST_FIS_FLAG

BAND_RAD = 0.05  # the paper's error bound, ±5e-2 rad
CHATTER_HZ = 10.0  # torque content above this is counted as chattering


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
    ) -> Result:
        """A run from its log, with its metrics computed. ``log`` holds the arrays by the names
        :meth:`aanexo._core.Simulation.log` gives them (``lam``, ``assist`` for ``flags``, …;
        ``lambdas``, ``alphas``, ``assists`` and ``tau_human`` may be missing); ``emg_raw`` is
        channel 0's sEMG at ``emg_fs``."""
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
        )
        r.compute_metrics()
        return r

    @property
    def e(self) -> np.ndarray:
        return self.q - self.q_d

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
        dt = float(self.t[1] - self.t[0]) if len(self.t) > 1 else 1.0
        usable = (self.flags == 0) & np.isfinite(self.alpha)
        m = {
            "error_min": e.min(axis=0).tolist(),
            "error_max": e.max(axis=0).tolist(),
            "error_rms": np.sqrt((e**2).mean(axis=0)).tolist(),
            "torque_min": tau.min(axis=0).tolist(),
            "torque_max": tau.max(axis=0).tolist(),
            "chattering_index": chattering_index(tau, 1.0 / dt).tolist(),
            "in_band_fraction": float(np.mean(np.abs(e[:, j]) <= BAND_RAD)),
            "lambda_min": float(self.lam.min()),
            "lambda_mean": float(self.lam.mean()),
            "lambda_max": float(self.lam.max()),
            "alpha_mean": float(self.alpha[usable].mean()) if usable.any() else None,
            "full_assistance_fraction": float(np.mean(self.flags != 0))
            if self.scenario.aan
            else 1.0,
            "sim_time_s": float(len(self.t) * dt),
            "wall_time_s": float(self.wall_time_s),
        }
        m.update(self.sharing_metrics())
        self.metrics = m
        return m

    def sharing_metrics(self) -> dict:
        """Who did the work, per joint: the exoskeleton's share of the positive work and of the
        torque impulse (exoskeleton + human; 1.0 on a joint the human does not drive, None where
        neither did anything, and None throughout for a session on the robot, where the human's
        torque is not measured), and the mean assistance level over the adapted joints (λ over
        its full-assistance value; 1.0 without adaptation)."""
        n = self.q.shape[1]
        dt = float(self.t[1] - self.t[0]) if len(self.t) > 1 else 0.0
        known = self.tau_human is not None  # a session on the robot does not measure it
        th = self.tau_human if known else np.zeros_like(self.tau)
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

        on = np.any(th != 0, axis=0)
        full = self.scenario.vector("controller", "lambda", n)
        if self.lambdas is not None and self.lambdas.shape[1]:
            level = float((self.lambdas / full[self.adapted_joints]).mean())
        else:
            level = 1.0
        unknown = [None] * n
        return {
            "exo_positive_work": w_exo.tolist(),
            "human_positive_work": w_hum.tolist() if known else unknown,
            "exo_work_share": share(w_exo, w_hum, on) if known else unknown,
            "exo_impulse_share": share(i_exo, i_hum, on) if known else unknown,
            "assistance_mean": level,
        }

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
        header = ",".join(cols)
        table = np.column_stack([np.asarray(v, dtype=float) for v in cols.values()])
        np.savetxt(d / f"{name}.csv", table, delimiter=",", header=header, comments="", fmt="%.10g")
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
    sliding-mode chattering (switching at the control rate) scores on the order of the gain."""
    from scipy import signal as sps  # loaded only when needed

    if len(tau) < 20 or fs <= 2 * CHATTER_HZ:
        return np.zeros(tau.shape[1])
    sos = sps.butter(2, CHATTER_HZ, "lowpass", fs=fs, output="sos")
    low = sps.sosfiltfilt(sos, tau, axis=0)
    return np.sqrt(((tau - low) ** 2).mean(axis=0))


def plant_model(sc: Scenario, controller: Model) -> Model:
    """The simulated robot: SPEC §4's uncertainty applied to the plant model."""
    m = sc.raw["model"]
    base = load_model(sc.path(m["plant"])) if m["plant"] else controller
    rho = float(m["rho"])
    n = base.dof
    if m["uncertainty"] == "none":
        plant = base
    elif m["uncertainty"] == "scaled":
        # The estimate is 20 % high: the real masses and inertias are the model's over 1 + ρ.
        plant = base.scaled_inertia(1.0 + rho)
    elif m["uncertainty"] == "random":
        rng = np.random.default_rng(m["seed"])
        plant = base.scaled(rng.uniform(1 - rho, 1 + rho, n), rng.uniform(1 - rho, 1 + rho, n))
    else:  # "parameters": every link's mass, COM and inertia on its own (Model.perturbed)
        try:
            plant = base.perturbed(rho, np.random.default_rng(m["seed"]))
        except ValueError as err:
            raise ScenarioError(f"{sc.source}: model: {err}") from None
    return with_limbs(sc, plant)


def with_limbs(sc: Scenario, plant: Model) -> Model:
    """The plant carrying the human's limb segments (``[human] limbs``) as point masses; the
    controller does not know them (an unmodelled load)."""
    for k, limb in enumerate(sc.raw.get("human", {}).get("limbs", [])):
        where = f"{sc.source}: human.limbs[{k}]"
        if not isinstance(limb, dict) or set(limb) - {"link", "mass", "com"}:
            raise ScenarioError(f"{where}: expected {{ link, mass, com }}")
        try:
            com = [float(c) for c in limb.get("com", [0.0, 0.0, 0.0])]
            plant = plant.with_point_mass(int(limb["link"]) - 1, float(limb["mass"]), com)
        except (KeyError, TypeError, ValueError) as err:
            raise ScenarioError(f"{where}: {err}") from None
    return plant


def muscle_effort(sc: Scenario, fs: float, rails=None) -> MuscleEffort:
    """The scenario's sEMG pipeline at ``fs``: its band, window, calibration, noise floor, and
    the amplifier's rails (the scenario's, or ``rails`` the recording's format states)."""
    e = sc.raw["emg"]
    return MuscleEffort(
        fs,
        band=tuple(e["band"]),
        window_s=e["window_s"],
        calibration_s=e["calibration_s"],
        rails=tuple(e["rails"]) if e["rails"] else rails,
        noise_floor=float(e["noise_floor"]),
    )


def emg_recording(sc: Scenario, duration: float, trajectory: Trajectory, whole: bool = False):
    """The scenario's sEMG: a synthetic subject (``emg.muscles``: one channel per muscle) or
    a recording — its ``emg.channel`` alone, or every channel with ``whole``."""
    e = sc.raw["emg"]
    src = e["source"]
    if src.startswith("synthetic:"):
        try:
            subject = int(src.split(":", 1)[1])
        except ValueError:
            raise ScenarioError(
                f"{sc.source}: emg.source: expected synthetic:N, got {src}"
            ) from None
        try:
            return synthetic(
                subject,
                duration,
                fs=float(e["fs"]),
                seed=e["seed"],
                trajectory=trajectory,
                muscles=list(e["muscles"]) or None,
            )
        except ValueError as err:
            raise ScenarioError(f"{sc.source}: emg: {err}") from None
    try:
        return load(sc.path(src), channel=None if whole else e["channel"])
    except RecordingError as err:
        raise ScenarioError(f"{sc.source}: emg.source: {err}") from None


def multi_channel(sc: Scenario) -> bool:
    """Whether the scenario needs the multi-joint controller: several ``[[aan]]``, or a joint's
    own channel list, or a synthetic subject with several muscles."""
    units = sc.aan_units
    named = any(u["channels"] or u["agonist"] or u["antagonist"] for u in units)
    return len(units) > 1 or named or bool(sc.has_emg and sc.raw["emg"]["muscles"])


@dataclass
class Wiring:
    """Which recording channels feed the pipelines, and each adapted joint's channels in them."""

    columns: list[int]  # recording column of each pipeline
    units: list[tuple]  # the controller's unit tuples (see _core.Controller.multi)
    specs: list  # the channel (label or index) each pipeline was first named by


def wiring(sc: Scenario, rec, fises: list, n: int) -> Wiring:
    """The scenario's adapted joints wired to the recording's channels (labels or indices)."""
    columns: list[int] = []
    specs: list = []

    def pipe(spec, where: str) -> int:
        try:
            col = rec.channel_index(spec)
        except RecordingError as err:
            raise ScenarioError(f"{sc.source}: {where}: {err}") from None
        if col not in columns:
            columns.append(col)
            specs.append(spec)
        return columns.index(col)

    default = sc.raw["emg"]["channel"]
    units = []
    for k, (u, fis) in enumerate(zip(sc.aan_units, fises, strict=True)):
        where = f"aan[{k}]"
        j = u["joint"] - 1
        if not 0 <= j < n:
            raise ScenarioError(f"{sc.source}: {where}.joint: must be in 1..{n}, got {u['joint']}")
        own = list(u["channels"])
        ag = [pipe(c, f"{where}.agonist") for c in u["agonist"]]
        an = [pipe(c, f"{where}.antagonist") for c in u["antagonist"]]
        chans = [pipe(c, f"{where}.channels") for c in own]
        for c in ag + an:
            if c not in chans:
                chans.append(c)
        if not chans:
            chans = [pipe(0 if default is None else default, f"{where} (emg.channel)")]
        local = {c: i for i, c in enumerate(chans)}
        weights = [float(w) for w in u["weights"]]
        if u["combine"] == "weighted" and len(weights) != len(chans):
            raise ScenarioError(
                f"{sc.source}: {where}.weights: expected {len(chans)} (one per channel), got "
                f"{len(weights)}"
            )
        units.append(
            (
                j,
                u["output"] - 1,
                fis,
                chans,
                u["combine"],
                weights,
                [local[c] for c in ag],
                [local[c] for c in an],
                float(u["blend"]),
            )
        )
    return Wiring(columns, units, specs)


@dataclass
class Built:
    """What a scenario turns into: the Rust controller and simulation, and their inputs."""

    controller: _core.Controller
    simulation: _core.Simulation
    plant: Model
    disturbances: list
    human: list[tuple[int, float]]
    emg: np.ndarray
    emg_fs: float
    aan_joint: int
    dt: float
    trajectory: Trajectory
    model: Model
    emg_rails: tuple[float, float] | None = None
    #: Every channel's sEMG, ``(samples, channels)`` (``emg`` is channel 0's).
    emg_all: np.ndarray | None = None
    #: The multi-joint wiring (None for the paper's one channel).
    wiring: Wiring | None = None


def build(sc: Scenario) -> Built:
    """The Rust controller and simulation for a scenario, and the sEMG replayed."""
    return build_with_plant(sc, None)


def build_with_plant(sc: Scenario, plant: Model | None) -> Built:
    """As :func:`build`, with the simulated robot given instead of derived from ``[model]``."""
    controller_model = load_model(sc.path(sc.raw["model"]["controller"]))
    n = controller_model.dof
    if plant is None:
        plant = plant_model(sc, controller_model)
    tr = sc.raw["trajectory"]
    way = np.deg2rad(np.asarray(tr["waypoints_deg"], dtype=float))
    if way.ndim != 2 or way.shape[1] != n:
        raise ScenarioError(
            f"{sc.source}: trajectory.waypoints_deg: expected rows of {n} angles, "
            f"got {tr['waypoints_deg']}"
        )
    try:
        traj = Trajectory(
            way,
            sc.vector("trajectory", "v_max", n),
            sc.vector("trajectory", "a_max", n),
            tr["dwell"],
            tr["repeats"],
        )
    except ValueError as err:
        raise ScenarioError(f"{sc.source}: trajectory: {err}") from None
    c = sc.raw["controller"]
    smc = (
        sc.vector("controller", "eta", n).tolist(),
        sc.vector("controller", "theta", n).tolist(),
        float(c["rho"]),
        sc.vector("controller", "disturbance_bound", n).tolist(),
    )
    lam = sc.vector("controller", "lambda", n).tolist()
    emg = np.zeros((0, 1))
    emg_fs = 0.0
    efforts: list = []
    file_rails: list = [None]
    fises = [load_fis(sc.path(u["fis"])) for u in sc.aan_units]
    multi = multi_channel(sc)
    wired = None
    if sc.has_emg:
        rec = emg_recording(sc, sc.duration, traj, whole=multi)
        emg_fs = rec.fs
        if multi:
            wired = wiring(sc, rec, fises, n)
            columns = wired.columns or [0]
        else:
            columns = [0]
        emg = rec.samples[:, columns].astype(float)
        file_rails = [rec.rails_of(c) for c in columns]
        try:
            efforts = [muscle_effort(sc, emg_fs, r).pipeline() for r in file_rails]
        except ValueError as err:
            raise ScenarioError(f"{sc.source}: emg: {err}") from None
    units = sc.aan_units
    joint = units[0]["joint"] - 1 if units else 3
    if not 0 <= joint < n:
        raise ScenarioError(f"{sc.source}: aan.joint: must be in 1..{n}, got {joint + 1}")
    try:
        stale = float(sc.raw["emg"]["stale_s"]) if sc.has_emg else 0.05
        if multi:
            ctrl = _core.Controller.multi(
                controller_model, traj, smc, lam, wired.units, efforts, stale
            )
        else:
            fis = fises[0] if fises else None
            output = units[0]["output"] - 1 if units else 0
            effort = efforts[0] if efforts else None
            ctrl = _core.Controller(
                controller_model, traj, smc, lam, joint, output, fis, effort, stale
            )
        dist = [
            (d["joint"] - 1, float(d["amplitude"]), float(d["period"]), float(d["phase"]))
            for d in sc.raw.get("disturbance", [])
        ]
        human = human_torques(sc)
        dt = 1.0 / float(c["rate_hz"])
        simulation = _core.Simulation(
            ctrl,
            plant,
            dist,
            human,
            dt,
            sc.raw["integrator"]["substeps"],
            sc.duration,
            emg.ravel().tolist(),
            emg_fs,
        )
    except ValueError as err:
        raise ScenarioError(f"{sc.source}: {err}") from None
    return Built(
        ctrl,
        simulation,
        plant,
        dist,
        human,
        emg[:, 0] if len(emg) else np.zeros(0),
        emg_fs,
        joint,
        dt,
        traj,
        controller_model,
        file_rails[0],
        emg,
        wired,
    )


def human_torques(sc: Scenario) -> list[tuple[int, float]]:
    """``[human]`` as ``[(0-based joint, gain)]``: ``joints``/``gains``, or ``joint``/``gain``."""
    h = sc.raw.get("human")
    if not h:
        return []
    joints, gains = h.get("joints", []), h.get("gains", [])
    if joints or gains:
        if len(joints) != len(gains):
            raise ScenarioError(
                f"{sc.source}: human: joints and gains: one gain per joint, got "
                f"{len(joints)} and {len(gains)}"
            )
        return [(int(j) - 1, float(g)) for j, g in zip(joints, gains, strict=True)]
    gain = h.get("gain", 0.0)
    return [(h.get("joint", 4) - 1, float(gain))] if gain != 0 else []


def simulate(scenario: Scenario | str, progress: Callable[[float], None] | None = None) -> Result:
    """Run a scenario (a :class:`Scenario`, a bundled name or a path). ``progress`` is called
    with the fraction done as the run goes."""
    sc = scenario if isinstance(scenario, Scenario) else Scenario.load(scenario)
    t0 = time.perf_counter()
    b = build(sc)
    sim = b.simulation
    chunk = max(1, sim.ticks // 50)
    while sim.done < sim.ticks:
        sim.advance(chunk)
        if progress:
            progress(sim.done / sim.ticks)
    wall = time.perf_counter() - t0
    log = sim.log()
    return Result.from_log(
        sc,
        log,
        emg_fs=b.emg_fs,
        emg_raw=b.emg[: len(log["emg_filtered"])],
        wall_time_s=wall,
        aan_joint=b.aan_joint,
        adapted_joints=b.controller.adapted_joints,
        emg_rails=b.emg_rails,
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
