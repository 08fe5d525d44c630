"""Sessions of a virtual subject, written as real session logs without a wall clock.

Each session is the bundled ``virtual-subject`` scenario (the paper's elbow exercise with the
person's own elbow torque, ``human.gain`` N·m at 100 % effort) through the runtime on the rig's
simulated motors in lock-step (:func:`aanexo.runtime.lockstep.lockstep`: the same ticks as
``aanexo run --motors sim``, as fast as the machine goes), recorded by the runtime's own log
writer (:class:`aanexo.runtime.log.SessionLog`) with what ``aanexo run --subject`` records: the
subject's id and file, the scenario, rig and model, the start time, every tick, the sEMG samples
and the events (the start, the supervisor's state changes with the stop's cause, a summary).

The start time is the log's ``started`` metadata, which ``aanexo run`` sets to the wall clock;
here it is the date the caller gives, so sessions a week apart take a second each.
(:meth:`SessionLog`'s message time stamps stay the writer's clock; nothing reads them.)
"""

from __future__ import annotations

import platform
from collections.abc import Sequence
from datetime import UTC, datetime, timedelta
from pathlib import Path

import numpy as np

from aanexo import __version__
from aanexo.runtime.errors import SessionError
from aanexo.runtime.exits import STATE_NAMES, STATES
from aanexo.runtime.log import SessionLog
from aanexo.scenario import Scenario, to_toml

#: The bundled scenario of the virtual subject.
SCENARIO = "virtual-subject"
#: A person who gets stronger: ``human.gain`` (N·m at 100 % effort) session by session.
IMPROVING_GAINS = (0.2, 0.45, 0.7, 0.95, 1.2, 1.45)
#: What a session's level sets, and the bundled scenario it is set in: the person's own torque
#: ``human.gain`` × effort (``virtual-subject``), or a simulated person's ``person.capability``
#: (``virtual-person``: a virtual patient who tracks the exercise, docs/persons.md).
LEVELS = {"human.gain": "virtual-subject", "person.capability": "virtual-person"}
#: A virtual patient who gets stronger: ``person.capability`` session by session.
IMPROVING_CAPABILITIES = (0.15, 0.25, 0.35, 0.45, 0.55, 0.65)
#: ``started`` as ``aanexo run`` writes it.
TIME_FORMAT = "%Y-%m-%dT%H:%M:%S%z"


def session(
    path: str | Path,
    subject_id: str,
    started: datetime,
    gain: float,
    seed: int = 0,
    scenario: str | Scenario | None = None,
    rig: str = "paper-x8",
    overrides: dict | None = None,
    faults: Sequence[str] = (),
    level: str = "human.gain",
) -> Path:
    """One session of the virtual subject ``subject_id`` on ``started``, the person's torque
    ``gain`` × effort on the elbow (or, with ``level = "person.capability"``, a simulated
    person of capability ``gain``), the synthetic sEMG (and the person's motor noise) drawn
    with ``seed``, written to ``path`` (which must not exist). ``overrides``: more scenario keys
    by dotted path; ``faults``: motor faults injected as ``aanexo run --fault`` takes them
    (``silent:4@20``: a session that stops before its end)."""
    from aanexo.runtime.faults import Fault
    from aanexo.runtime.lockstep import lockstep
    from aanexo.runtime.prepare import prepare
    from aanexo.runtime.rig import Rig
    from aanexo.runtime.subject import Subject

    if level not in LEVELS:
        raise SessionError(f"level: expected one of {', '.join(LEVELS)}, got {level!r}")
    scenario = LEVELS[level] if scenario is None else scenario
    base = scenario if isinstance(scenario, Scenario) else Scenario.load(scenario)
    seeds = {"emg.seed": int(seed)}
    if level == "person.capability":
        seeds["person.seed"] = int(seed)
    extra = {}
    if level == "person.capability":
        # The controller knows the person's arm, as after identifying the arm with the person
        # in it (docs/identification.md): the observer's torque is then the person's own, not
        # their arm's weight. The plant is the robot (with the scenario's uncertainty) carrying
        # the arm.
        extra = {"model.controller": _with_arm_model(base, path), "model.plant": "paper"}
    sc = base.with_overrides({level: float(gain), **seeds, **extra, **(overrides or {})})
    r = Rig.load(rig)
    subject = Subject.from_text(
        f'[subject]\nid = "{subject_id}"\ndescription = "virtual: {level} = {gain:g}, '
        f'emg.seed = {seed}"\n',
        source=f"{subject_id}.toml",
    )
    prep = prepare(sc, r, subject=subject)
    if prep.unstable:
        raise SessionError(prep.unstable)
    injected = [Fault.parse(f) for f in faults]
    if any(not f.on_motor for f in injected):
        raise SessionError("virtual sessions take motor faults only (silent, error, stuck, frozen)")
    ticks = lockstep(prep, faults=injected)
    b = prep.built
    meta = {
        "aanexo": __version__,
        "python": platform.python_version(),
        "platform": platform.platform(),
        "scenario": prep.scenario.name,
        "rig": r.name or r.source,
        "motors": "sim",
        "rate_hz": f"{prep.rate:g}",
        "duration_s": f"{prep.duration:g}",
        "emg": prep.scenario.raw["emg"]["source"] if prep.scenario.has_emg else "none",
        "emg_fs": f"{b.emg_fs:g}",
        "schedule": (
            f"fine_every={r.runtime['fine_every']} status_every={r.runtime['status_every']}"
        ),
        "faults": " ".join(f"{f.kind}:{f.motor}@{f.at}" for f in injected),
        "started": started.strftime(TIME_FORMAT),
        "rest_pose_deg": " ".join(f"{np.rad2deg(x):.2f}" for x in prep.runtime.rest_pose),
        "torque_limits_nm": " ".join(f"{x:g}" for x in prep.runtime.torque_limits),
        "virtual": f"lock-step; {level} = {gain:g}; emg.seed = {seed}",
        **subject.meta(),
    }
    attachments = {
        "scenario.toml": to_toml(prep.scenario.raw),
        "rig.toml": r.text,
        "model.toml": b.model.to_toml_string(),
        "subject.toml": subject.text,
    }
    log = SessionLog(path, prep.names, meta, attachments)
    period_us = 1e6 / prep.rate
    t = ticks["t"]
    emg = b.emg if b.emg is not None else np.zeros((0, 1))
    emg_t = np.arange(len(emg)) / b.emg_fs if len(emg) else np.zeros(0)
    cuts = np.searchsorted(emg_t, t, side="right")
    log.event(0.0, "subject", "; ".join(f"{k}: {v}" for k, v in subject.meta().items()))
    log.event(0.0, "start", f"lock-step, {prep.rate:g} Hz, sim motors (virtual subject)")
    rows = np.column_stack([ticks[k] for k in prep.names])
    state = ticks["state"].astype(int)
    code, _, cat, text = prep.runtime.cause
    prev, lo = 0, 0
    for k, row in enumerate(rows):
        log.tick(row, (period_us, 0.0, 0.0, 0))
        hi = int(cuts[k])
        if hi > lo:
            log.emg(
                float(t[k]), emg_t[lo:hi], [], emg[lo:hi] if emg.shape[1] > 1 else emg[lo:hi, 0]
            )
            lo = hi
        if state[k] != prev:
            stopping = state[k] >= STATES["stopping"]
            kind = "stop" if stopping else "state"
            why = f": {text} (category {cat})" if code and stopping else ""
            was, now = STATE_NAMES[int(prev)], STATE_NAMES[int(state[k])]
            log.event(float(t[k]), kind, f"{was} -> {now}{why}")
            prev = state[k]
    log.event(float(t[-1]), "summary", f"stop: {text} (category {cat}); lock-step")
    log.close()
    if log.error is not None:
        raise SessionError(log.error)
    return Path(path)


def _with_arm_model(sc: Scenario, path: str | Path) -> str:
    """The paper's model with the scenario's ``[person] limbs`` on it (what identifying the arm
    with the person in it gives), written beside the session log ``path`` (``.NAME-model.toml``,
    read when the session is prepared and attached to its log)."""
    from aanexo.model import load_model

    m = load_model("paper")
    for limb in sc.raw.get("person", {}).get("limbs", []):
        com = [float(c) for c in limb.get("com", [0.0, 0.0, 0.0])]
        m = m.with_point_mass(int(limb["link"]) - 1, float(limb["mass"]), com)
    out = Path(path).with_name(f".{Path(path).stem}-model.toml")
    out.write_text(m.to_toml_string(), encoding="utf-8")
    return str(out)


def subject(
    out: str | Path,
    subject_id: str = "V01",
    gains: Sequence[float] = IMPROVING_GAINS,
    seed: int = 0,
    start: datetime | None = None,
    every_days: float = 7.0,
    progress=None,
    **kwargs,
) -> list[Path]:
    """One session a gain (a level of ``kwargs["level"]``, :func:`session`), ``every_days``
    apart from ``start`` (default 2025-01-06 09:00 UTC), session ``k``'s sEMG drawn with
    ``seed + k``: ``OUT/SUBJECT-sK.mcap``. ``progress(line)`` hears of each session written."""

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    t0 = start or datetime(2025, 1, 6, 9, 0, tzinfo=UTC)
    paths = []
    for k, g in enumerate(gains):
        p = out / f"{subject_id}-s{k + 1:02d}.mcap"
        when = t0 + timedelta(days=every_days * k)
        session(p, subject_id, when, g, seed + k, **kwargs)
        if progress is not None:
            level = kwargs.get("level", "human.gain")
            progress(f"wrote {p} ({when:%Y-%m-%d}, {level} = {g:g}, emg.seed = {seed + k})")
        paths.append(p)
    return paths
