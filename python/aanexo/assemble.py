"""A scenario assembled into the engine's objects, in one place.

:func:`build` turns a validated :class:`~aanexo.scenario.Scenario` into what runs: the
controller's model and the simulated plant (SPEC §4's uncertainty, the human's limbs), the
trajectory, the sEMG and its pipelines wired to the adapted joints, the Rust controller and the
closed-loop simulation. The simulator (:func:`aanexo.sim.simulate`), the runtime
(:func:`aanexo.runtime.prepare.prepare`), studies and reports all take their objects from here.

What the scenario file alone decides was checked when it was read (:mod:`aanexo.scenario`);
what needs the controller's model (its number of joints: per-joint settings, the trajectory,
the joints the tables name) is checked by :meth:`~aanexo.scenario.Scenario.check_joints` before
anything is built. Assembly itself checks nothing; what it passes on is what only the named
files can refuse (a recording's channel names, a FIS file) and what the engine's constructors
refuse (a limb on a link the plant lacks, a trajectory it cannot follow). Each is a
:class:`~aanexo.scenario.ScenarioError` of one line naming the scenario file.

Settings cross into the engine by name: mappings keyed by the Rust fields' names, per-joint
settings and samples as numpy arrays (see ``aanexo/_core.pyi``).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from aanexo import _core, laws
from aanexo.emg import MuscleEffort, RecordingError, load, synthetic
from aanexo.emg.recording import Recording
from aanexo.emg.synthetic import carrier_sos, muscle_table, subject_profiles
from aanexo.fuzzy import load_fis
from aanexo.model import Model, load_model
from aanexo.scenario import PERSON_EMG, PERSON_PER_JOINT, Scenario, ScenarioError, synthetic_subject
from aanexo.trajectory import Trajectory

#: How long without an sEMG sample counts as lost when the scenario has no ``[emg]``, s.
DEFAULT_STALE_S = 0.05


@dataclass
class Wiring:
    """Which recording channels feed the pipelines, and each adapted joint's channels in them."""

    columns: list[int]  # recording column of each pipeline
    units: list[dict[str, Any]]  # the adapted joints by name (``_core.Controller``'s ``units``)
    specs: list  # the channel (label or index) each pipeline was first named by


@dataclass(kw_only=True)
class Built:
    """What a scenario turns into: the Rust controller and simulation, and their inputs."""

    controller: _core.Controller
    simulation: _core.Simulation
    plant: Model
    #: The plant's disturbances by name: ``{"joint": 0-based, "amplitude", "period", "phase"}``.
    disturbances: list[dict[str, Any]]
    #: The human's torque by name: ``{"joint": 0-based, "gain": N·m}`` each.
    human: list[dict[str, Any]]
    #: The simulated person (``_core.Simulation``'s ``person``), None without ``[person]``.
    person: dict[str, Any] | None
    #: The sEMG the pipelines replay, ``(samples, pipelines)`` (no rows without ``[emg]``).
    emg: np.ndarray
    emg_fs: float
    dt: float
    trajectory: Trajectory
    model: Model
    #: The adapted joints wired to the recording's channels (none without ``[aan]``).
    wiring: Wiring
    #: Per pipeline, the rails the recording's format states (None where it states none).
    emg_rails: list[tuple[float, float] | None]
    #: The joint the logs' summary columns follow (:meth:`Scenario.lead_joint`), 0-based.
    aan_joint: int


def build(sc: Scenario, plant: Model | None = None, law_dt: float | None = None) -> Built:
    """The Rust controller and simulation for a scenario, and the sEMG they replay; ``plant``
    is the simulated robot instead of the one ``[model]`` describes; ``law_dt`` the period a
    Python law is constructed for when the controller runs at another rate than the scenario's
    (the runtime's tick)."""
    model = controller_model(sc)
    n = model.dof
    sc.check_joints(n)
    dt = 1.0 / float(sc.raw["controller"]["rate_hz"])
    if plant is None:
        plant = plant_model(sc, model)
    traj = trajectory(sc, n)
    fises = [load_fis(sc.path(u["fis"])) for u in sc.aan_units]
    rec = emg_recording(sc, sc.duration, traj) if sc.has_emg else None
    wired = wiring(sc, rec, fises)
    if rec is None:
        emg, emg_fs, rails, efforts = np.zeros((0, 1)), 0.0, [], []
    else:
        emg, emg_fs = rec.samples[:, wired.columns].astype(float), rec.fs
        if rec.n_samples == 0:  # the person's muscles give it as the loop runs
            emg = np.zeros((0, max(1, len(wired.columns))))
        rails = [rec.rails_of(c) for c in wired.columns]
        try:
            efforts = [muscle_effort(sc, emg_fs, r).pipeline() for r in rails]
        except ValueError as err:
            raise ScenarioError(f"{sc.source}: emg: {err}") from None
    stale = float(sc.raw["emg"]["stale_s"]) if sc.has_emg else DEFAULT_STALE_S
    dist = disturbances(sc)
    human = human_torques(sc)
    muscles = [rec.channels[c] for c in wired.columns] if rec is not None else []
    who = person(
        sc, model, dt, emg_fs, muscles if sc.raw.get("emg", {}).get("source") == PERSON_EMG else []
    )
    law = control_law(sc, model, dt if law_dt is None else law_dt)
    try:
        ctrl = _core.Controller(
            model,
            traj,
            **law,
            units=wired.units,
            efforts=efforts,
            stale_s=stale,
        )
        ctrl.set_observer_gain(sc.vector("observer", "gain", n))
        simulation = _core.Simulation(
            ctrl,
            plant,
            disturbances=dist,
            human=human,
            dt=dt,
            substeps=sc.raw["integrator"]["substeps"],
            duration=sc.duration,
            emg=emg,
            emg_fs=emg_fs,
            person=who,
        )
    except ValueError as err:
        raise ScenarioError(f"{sc.source}: {err}") from None
    return Built(
        controller=ctrl,
        simulation=simulation,
        plant=plant,
        disturbances=dist,
        human=human,
        person=who,
        emg=emg,
        emg_fs=emg_fs,
        dt=dt,
        trajectory=traj,
        model=model,
        wiring=wired,
        emg_rails=rails,
        aan_joint=sc.lead_joint(n),
    )


def controller_model(sc: Scenario) -> Model:
    """The model the controller computes with (``model.controller``)."""
    return load_model(sc.path(sc.raw["model"]["controller"]))


def plant_model(sc: Scenario, controller: Model) -> Model:
    """The simulated robot: SPEC §4's uncertainty applied to the plant model, carrying the
    human's limbs."""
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


def model_text(spec: str, model: Model) -> str:
    """A model in words, for a log or a report: where it came from and what it is
    (``paper ('paper', 4 joints)``)."""
    return f"{spec} ({model.name!r}, {model.dof} joints)"


def plant_text(sc: Scenario, plant: Model) -> str:
    """The simulated robot in words, as :func:`plant_model` builds it: its model, the
    uncertainty applied to it and the human's limbs it carries."""
    m = sc.raw["model"]
    rho, seed = float(m["rho"]), m["seed"]
    parts = [model_text(sc.path(m["plant"] or m["controller"]), plant)]
    if m["uncertainty"] == "scaled":
        parts.append(f"masses and inertias / (1 + {rho:g})")
    elif m["uncertainty"] == "random":
        parts.append(f"each link's mass and inertia × U[1 − {rho:g}, 1 + {rho:g}] (seed {seed})")
    elif m["uncertainty"] == "parameters":
        parts.append(f"every link's mass, COM and inertia perturbed by up to {rho:g} (seed {seed})")
    for table in ("human", "person"):
        for limb in sc.raw.get(table, {}).get("limbs", []):
            parts.append(f"{float(limb['mass']):g} kg of limb on link {int(limb['link'])}")
    return ", ".join(parts)


def with_limbs(sc: Scenario, plant: Model, tables=("human", "person")) -> Model:
    """The plant carrying the human's limb segments (``[human] limbs`` and the person's arm,
    ``[person] limbs``) as point masses; the controller does not know them (an unmodelled
    load)."""
    for table in tables:
        for k, limb in enumerate(sc.raw.get(table, {}).get("limbs", [])):
            com = [float(c) for c in limb.get("com", [0.0, 0.0, 0.0])]
            try:
                plant = plant.with_point_mass(int(limb["link"]) - 1, float(limb["mass"]), com)
            except ValueError as err:  # the link is not one of the plant's
                raise ScenarioError(f"{sc.source}: {table}.limbs[{k}]: {err}") from None
    return plant


def person(
    sc: Scenario, model: Model, dt: float, emg_fs: float, muscles: list[str]
) -> dict[str, Any] | None:
    """``[person]`` as ``_core.Simulation`` takes it (None without one): per-joint settings as
    arrays of the model's joints, their arm on the controller's model, deciding every ``dt``
    s, and ``muscles`` (the sEMG channels their muscles give, by name in
    ``data/subjects.toml``) as joint and role with the carrier's band-pass at ``emg_fs``."""
    p = sc.raw.get("person")
    if p is None:
        return None
    n = model.dof
    out: dict[str, Any] = {
        k: p[k]
        for k in (
            "kind",
            "delay_s",
            "noise",
            "spasticity_speed",
            "fatigue_rate",
            "recovery_rate",
            "forgetting",
            "learning",
            "cocontraction",
            "seed",
        )
    }
    for key in PERSON_PER_JOINT:
        if key == "max_torque" and p.get(key) is None:
            out[key] = np.asarray(model.effort_limits, dtype=float).tolist()
        else:
            out[key] = sc.vector("person", key, n).tolist()
    out["seed"] = int(p["seed"]) & (2**64 - 1)
    out["robot"] = model
    out["arm"] = with_limbs(sc, model, ("person",))
    out["dt"] = float(dt)
    table = muscle_table()
    profile = subject_profiles()[1]
    wired = []
    for name in muscles:
        if name not in table:
            raise ScenarioError(
                f"{sc.source}: emg.muscles: unknown muscle '{name}' (known: {', '.join(table)})"
            )
        j = int(table[name]["joint"]) - 1
        if not 0 <= j < n:
            raise ScenarioError(
                f"{sc.source}: emg.muscles: {name} moves joint {j + 1}, the model has {n}"
            )
        wired.append((j, table[name]["role"] == "flexor"))
    out["muscles"] = wired
    out["emg_mv"] = float(profile["amplitude_mv"])
    out["emg_floor_mv"] = 1e-3 * float(profile["noise_floor_uv"])
    out["carrier"] = carrier_sos(profile, emg_fs).tolist() if wired else []
    return out


def trajectory(sc: Scenario, n: int) -> Trajectory:
    """``[trajectory]`` for a model of ``n`` joints."""
    tr = sc.raw["trajectory"]
    if tr["kind"] == "fourier":
        try:
            return Trajectory.fourier(
                np.deg2rad(tr["offset_deg"]),
                np.asarray(tr["a"], dtype=float),
                np.asarray(tr["b"], dtype=float),
                tr["period_s"],
                tr["periods"],
                tr["ramp_periods"],
            )
        except ValueError as err:
            raise ScenarioError(f"{sc.source}: trajectory: {err}") from None
    try:
        return Trajectory(
            np.deg2rad(np.asarray(tr["waypoints_deg"], dtype=float)),
            sc.vector("trajectory", "v_max", n),
            sc.vector("trajectory", "a_max", n),
            tr["dwell"],
            tr["repeats"],
        )
    except ValueError as err:
        raise ScenarioError(f"{sc.source}: trajectory: {err}") from None


def control_law(sc: Scenario, model: Model, dt: float) -> dict[str, Any]:
    """The scenario's law as ``_core.Controller`` takes it: a built-in law's name and its
    parameters (per joint as arrays of the model's joints), or a Python law constructed for
    ``model`` (:mod:`aanexo.laws`) and its name."""
    name = sc.law
    if laws.is_python(name):
        where = f"{sc.source}: controller.law"
        params = sc.raw["controller"]["params"]
        law = laws.construct(name, sc.base_dir, where, model, params, dt)
        return {"law": law, "law_name": name}
    n = model.dof
    per_joint = set(sc.law_params(per_joint=True))
    return {
        "law": name,
        "params": {
            k: sc.vector("controller", k, n) if k in per_joint else float(sc.raw["controller"][k])
            for k in sc.law_params()
        },
    }


def disturbances(sc: Scenario) -> list[dict[str, Any]]:
    """``[[disturbance]]`` by name (``_core.Simulation``'s ``disturbances``), joints 0-based."""
    return [
        {
            "joint": d["joint"] - 1,
            "amplitude": float(d["amplitude"]),
            "period": float(d["period"]),
            "phase": float(d["phase"]),
        }
        for d in sc.raw.get("disturbance", [])
    ]


def human_torques(sc: Scenario) -> list[dict[str, Any]]:
    """``[human]`` by name (``_core.Simulation``'s ``human``), joints 0-based: ``joints`` and
    ``gains``, or ``joint`` and ``gain``."""
    h = sc.raw.get("human")
    if not h:
        return []
    joints, gains = h.get("joints", []), h.get("gains", [])
    if joints or gains:
        return [{"joint": int(j) - 1, "gain": float(g)} for j, g in zip(joints, gains, strict=True)]
    gain = h.get("gain", 0.0)
    return [{"joint": h.get("joint", 4) - 1, "gain": float(gain)}] if gain != 0 else []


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


def emg_recording(sc: Scenario, duration: float, trajectory: Trajectory):
    """The scenario's sEMG, every channel: a synthetic subject (``emg.muscles``: one channel per
    muscle) or a recording."""
    e = sc.raw["emg"]
    if e["source"] == PERSON_EMG:
        # No samples yet: the simulated person's muscles give them as the loop runs.
        names = list(e["muscles"]) or ["biceps"]
        fs = float(e["fs"])
        return Recording(
            np.zeros((0, len(names))), fs, names, ["mV"] * len(names), None, PERSON_EMG
        )
    subject = synthetic_subject(e["source"], sc.source)
    if subject is not None:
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
        return load(sc.path(e["source"]))
    except RecordingError as err:
        raise ScenarioError(f"{sc.source}: emg.source: {err}") from None


def wiring(sc: Scenario, rec, fises: list) -> Wiring:
    """The scenario's adapted joints wired to the recording's channels (labels or indices):
    one pipeline per channel any joint names, ``emg.channel`` (the first by default) for a
    joint that names none, and for the effort of a scenario that adapts no joint. Without
    ``rec`` (no ``[emg]``, hence no ``[aan]``) there is no pipeline."""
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

    if rec is None:
        return Wiring([], [], [])
    default = sc.raw["emg"]["channel"]
    default = 0 if default is None else default
    units = []
    one = isinstance(sc.raw.get("aan"), dict)
    for k, (u, fis) in enumerate(zip(sc.aan_units, fises, strict=True)):
        where = "aan" if one else f"aan[{k}]"
        ag = [pipe(c, f"{where}.agonist") for c in u["agonist"]]
        an = [pipe(c, f"{where}.antagonist") for c in u["antagonist"]]
        chans = [pipe(c, f"{where}.channels") for c in u["channels"]]
        for c in ag + an:
            if c not in chans:
                chans.append(c)
        if not chans:
            chans = [pipe(default, "emg.channel")]
        local = {c: i for i, c in enumerate(chans)}
        weights = [float(w) for w in u["weights"]]
        if u["combine"] == "weighted" and len(weights) != len(chans):
            raise ScenarioError(
                f"{sc.source}: {where}.weights: expected {len(chans)} (one per channel), got "
                f"{len(weights)}"
            )
        units.append(
            {
                "joint": u["joint"] - 1,
                "output": u["output"] - 1,
                "fis": fis,
                "channels": chans,
                "combine": u["combine"],
                "weights": weights,
                "agonist": [local[c] for c in ag],
                "antagonist": [local[c] for c in an],
                "blend": float(u["blend"]),
            }
        )
    if not columns:
        pipe(default, "emg.channel")
    return Wiring(columns, units, specs)
