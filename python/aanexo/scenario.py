"""Scenarios: everything one closed-loop run needs, as a TOML file (see ``docs/guide.md``).

Bundled: ``paper-smc`` (Section 5.1, no assistance), ``paper-aan-s1`` … ``paper-aan-s4``
(Section 5.2, with assistance, subjects 1–4), and ``shoulder-elbow-s1`` … ``-s4`` (the paper's
future work: shoulder and elbow adapted from four muscles). Paths inside a scenario file
(models, ``.fis``, recordings) are relative to the file.
"""

from __future__ import annotations

import keyword
import os
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any, Literal, get_args

import msgspec
import numpy as np

from aanexo._files import (
    Table,
    as_dict,
    decode,
    described,
    dump_toml,
    integer,
    number,
    parse_toml,
    read_text,
)
from aanexo.errors import AanexoError
from aanexo.laws import BUILT_IN, DEFAULT_LAW, LawError, check_name, is_python

PAPER_SCENARIOS = ("paper-smc", "paper-aan-s1", "paper-aan-s2", "paper-aan-s3", "paper-aan-s4")
#: The paper's future work: the shoulder and the elbow adapted, four muscles (docs/guide.md).
MULTI_JOINT_SCENARIOS = tuple(f"shoulder-elbow-s{k}" for k in range(1, 5))
#: A person's own torque that sessions can raise (``aanexo subject simulate``, docs/progress.md).
VIRTUAL_SCENARIOS = ("virtual-subject", "virtual-person")
#: The base of the aan-bench study: a law and a simulated person (docs/persons.md).
BENCH_SCENARIOS = ("aan-bench",)
BUNDLED_SCENARIOS = PAPER_SCENARIOS + MULTI_JOINT_SCENARIOS + VIRTUAL_SCENARIOS + BENCH_SCENARIOS


class ScenarioError(AanexoError):
    """A scenario that cannot be run: the message names the file and the key."""


Uncertainty = Literal["none", "scaled", "random", "parameters"]
Combine = Literal["max", "mean", "weighted", "direction"]
UNCERTAINTY, COMBINE = get_args(Uncertainty), get_args(Combine)

# --- the schema: one Table per table of the file, every key with its default (the paper's) ---

#: An sEMG channel: a label of the recording (or of ``emg.muscles``), or its 0-based index.
Channel = described(str | int, expected="channel labels or indices")
#: A per-joint setting: one number for every joint, or one per joint.
PerJoint = float | list[float]


class ScenarioTable(Table):
    name: str
    description: str = ""
    duration: number(gt=0) = 90.0


class ModelTable(Table):
    controller: str = "paper"
    plant: str = ""
    uncertainty: Uncertainty = "scaled"
    rho: float = 0.2
    seed: int = 0


def _law_field(p: dict[str, Any]) -> tuple:
    """A built-in law's parameter as a field of ``[controller]``: its name (``lambda`` is
    ``lambda_`` in Python), type and default (one number, or the paper arm's one per joint)."""
    d, name = p["default"], p["name"]
    if p["per_joint"] and len(d) > 1:
        kw: dict[str, Any] = {"default_factory": lambda d=d: list(d)}
    else:
        kw = {"default": d[0]}
    attr = name + "_" if keyword.iskeyword(name) else name
    return (attr, PerJoint if p["per_joint"] else float, msgspec.field(**kw, name=name))


def _controller_table() -> type:
    """``[controller]``: the rate, the law, a Python law's ``params``, and every built-in
    law's parameters (each law takes its own: :func:`_check_law`), from the engine's table."""
    fields: list[tuple] = [
        ("rate_hz", number(gt=0), 1000.0),
        ("law", str, DEFAULT_LAW),
        ("params", dict[str, Any], msgspec.field(default_factory=dict)),
    ]
    seen = {"rate_hz", "law", "params"}
    for law in BUILT_IN.values():
        for p in law["params"]:
            if p["name"] not in seen:
                seen.add(p["name"])
                fields.append(_law_field(p))
    return msgspec.defstruct("ControllerTable", fields, bases=(Table,), forbid_unknown_fields=True)


ControllerTable = _controller_table()


class AanTable(Table):
    enabled: bool = True
    fis: str = "paper"
    joint: int = 4
    output: int = 1
    # Several muscles: the channels that feed this joint, and how their efforts combine
    # (docs/guide.md).
    channels: list[Channel] = []
    combine: Combine = "max"
    weights: list[float] = []
    agonist: list[Channel] = []
    antagonist: list[Channel] = []
    blend: float = 0.05


class TrajectoryTable(Table):
    """``kind = "waypoints"``: trapezoidal moves through the waypoints (the paper's);
    ``kind = "fourier"``: an excitation for identification (docs/identification.md), per joint
    ``offset + s(t) Σ_l [a_l/(ωl) sin(ωlt) − b_l/(ωl) cos(ωlt)]``, ``ω = 2π/period_s``, over
    ``periods`` periods, the envelope ``s`` growing over the first ``ramp_periods`` and fading
    over the last. ``v_max`` and ``a_max`` also bound the runtime's lead-in move."""

    kind: Literal["waypoints", "fourier"] = "waypoints"
    waypoints_deg: list[list[float]] = msgspec.field(
        default_factory=lambda: [[0.0, 0.0, 0.0, 0.0], [0.0, 0.0, 0.0, 120.0], [0.0] * 4]
    )
    v_max: PerJoint = 0.24
    a_max: PerJoint = 1.0
    dwell: float = 0.0
    repeats: int = 5
    offset_deg: list[float] = []
    a: list[list[float]] = []
    b: list[list[float]] = []
    period_s: number(gt=0) = 10.0
    periods: integer(ge=1) = 6
    ramp_periods: integer(ge=1) = 1


class ObserverTable(Table):
    """The momentum observer's gain ``K_O`` (1/s): one number, or one per joint."""

    gain: PerJoint = 20.0


class DisturbanceTable(Table):
    joint: int = 4
    amplitude: float = 0.5
    period: float = 2.0
    phase: float = 0.0


class EmgTable(Table):
    source: str
    channel: str | int | None = None
    seed: int = 0
    fs: float = 2000.0
    band: list[float] = msgspec.field(default_factory=lambda: [20.0, 150.0])
    window_s: float = 0.2
    calibration_s: float = 10.0
    stale_s: float = 0.05
    rails: list[float] = []
    noise_floor: float = 0.0
    # synthetic:N only: the muscles to record (data/subjects.toml [muscles]); none: the biceps
    # alone, as the paper.
    muscles: list[str] = []


class Limb(Table):
    """A segment of the human's limb the plant carries (``link`` and ``mass`` are needed)."""

    link: int | None = None
    mass: float | None = None
    com: list[float] = msgspec.field(default_factory=lambda: [0.0, 0.0, 0.0])


class HumanTable(Table):
    """The human's own torque gain·α in the flexion direction (SPEC §7): on one joint, or on
    several (``joints``, ``gains``, each driven by its adapted joint's effort)."""

    gain: float = 0.0
    joint: int = 4
    joints: list[int] = []
    gains: list[float] = []
    limbs: list[described(Limb, expected="{ link, mass, com }")] = []


class PersonTable(Table):
    """The simulated person in the exoskeleton (docs/persons.md): ``kind`` passive, tracking or
    slacking; per joint their ``capability`` (0 paralysed … 1 healthy) of ``max_torque`` (N·m;
    default the controller's model's effort limits), their muscles' impedance toward the target
    (``stiffness``, ``damping``) and their voluntary PD on the state they perceived ``delay_s``
    ago, motor noise, spasticity, fatigue, the slacking learner's forgetting and
    learning, their arm (``limbs``: carried by the plant, compensated by the person) and the
    muscles' co-contraction. With ``emg.source = "person"`` their muscles give the sEMG."""

    kind: Literal["passive", "tracking", "slacking"] = "tracking"
    capability: PerJoint = 1.0
    max_torque: PerJoint | None = None
    stiffness: PerJoint = 10.0
    damping: PerJoint = 1.0
    kp: PerJoint = 2.0
    kd: PerJoint = 0.3
    delay_s: number(ge=0) = 0.15
    noise: number(ge=0) = 0.05
    spasticity: PerJoint = 0.0
    spasticity_speed: number(ge=0) = 1.0
    fatigue_rate: number(ge=0) = 0.0
    recovery_rate: number(ge=0) = 0.0
    forgetting: number(ge=0, le=1) = 0.8
    learning: number(ge=0) = 20.0
    cocontraction: number(ge=0, le=1) = 0.15
    limbs: list[described(Limb, expected="{ link, mass, com }")] = []
    seed: int = 0


class IntegratorTable(Table):
    substeps: integer(ge=1) = 1


class ScenarioFile(Table):
    """A scenario file: ``[scenario]`` is needed, every other table has its defaults;
    ``[aan]`` (one table or ``[[aan]]``), ``[[disturbance]]``, ``[emg]`` and ``[human]`` are
    left out when not given."""

    scenario: ScenarioTable
    model: ModelTable = msgspec.field(default_factory=ModelTable)
    controller: ControllerTable = msgspec.field(default_factory=ControllerTable)
    aan: AanTable | list[AanTable] | None = None
    trajectory: TrajectoryTable = msgspec.field(default_factory=TrajectoryTable)
    disturbance: list[DisturbanceTable] | None = None
    emg: EmgTable | None = None
    human: HumanTable | None = None
    person: PersonTable | None = None
    integrator: IntegratorTable = msgspec.field(default_factory=IntegratorTable)
    observer: ObserverTable = msgspec.field(default_factory=ObserverTable)


#: The single tables a scenario may leave out, which ``--set TABLE.KEY=…`` begins.
OPTIONAL_TABLES: dict[str, type] = {
    "aan": AanTable,
    "emg": EmgTable,
    "human": HumanTable,
    "person": PersonTable,
}

#: ``emg.source`` for the sEMG of the simulated person's muscles (``[person]``).
PERSON_EMG = "person"

#: ``[person]``'s per-joint settings.
PERSON_PER_JOINT = (
    "capability",
    "max_torque",
    "stiffness",
    "damping",
    "kp",
    "kd",
    "spasticity",
)

#: The per-joint settings (a number for every joint, or one per joint), by table and key,
#: beside the law's own (:meth:`Scenario.law_params`).
PER_JOINT = [("observer", "gain")]

#: ``[controller]``'s keys that are no law's parameter.
CONTROLLER_KEYS = ("rate_hz", "law", "params")


#: Every built-in law's parameter names.
ALL_LAW_PARAMS = {p["name"] for law in BUILT_IN.values() for p in law["params"]}


def _own_params(law: str) -> set[str]:
    """The keys of ``[controller]`` that are the law's parameters (none for a Python law)."""
    return set() if is_python(law) else {p["name"] for p in BUILT_IN[law]["params"]}


def _check_law(given, f: ScenarioFile, source: str) -> None:
    """``[controller] law`` names a built-in law or ``python:MODULE:CLASS``; the keys the user
    gave (``given``) are the law's own: another law's parameter, or ``[controller.params]``
    for a built-in law, is refused."""
    law = f.controller.law
    try:
        check_name(law, f"{source}: controller.law")
    except LawError as err:
        raise ScenarioError(str(err)) from None
    own = _own_params(law)
    for key in given:
        if key in CONTROLLER_KEYS or key in own:
            continue
        whose = [n for n, info in BUILT_IN.items() if any(p["name"] == key for p in info["params"])]
        if is_python(law):
            raise ScenarioError(
                f"{source}: controller.{key}: a parameter of {' and '.join(whose)}; a Python "
                "law's parameters go in [controller.params]"
            )
        raise ScenarioError(
            f"{source}: controller.{key}: not a parameter of law {law} (its: "
            f"{', '.join(sorted(own))}); it is {' and '.join(whose)}'s"
        )
    if f.controller.params and not is_python(law):
        raise ScenarioError(
            f"{source}: controller.params: only a Python law (python:MODULE:CLASS) takes "
            f"[controller.params]; {law}'s parameters are keys of [controller]"
        )


def synthetic_subject(value: str, source: str) -> int | None:
    """The subject N of an ``emg.source`` of ``synthetic:N`` (None for a recording's path)."""
    if not value.startswith("synthetic:"):
        return None
    try:
        return int(value.split(":", 1)[1])
    except ValueError:
        raise ScenarioError(f"{source}: emg.source: expected synthetic:N, got {value}") from None


def check_period(period_s: float, rate_hz: float, where: str) -> None:
    """A Fourier excitation's period must be a whole number of control ticks (so every period
    samples the same points)."""
    ticks = period_s * rate_hz
    if abs(ticks - round(ticks)) > 1e-6 * max(1.0, ticks):
        raise ScenarioError(
            f"{where}: must be a whole number of ticks at {rate_hz:g} Hz, got {period_s:g} s "
            f"({ticks:.3f} ticks)"
        )


def _check(f: ScenarioFile, source: str) -> None:
    """What the schema cannot say and the file alone decides: an [aan] needs an [emg], a
    combination needs its channels, one gain per joint, each limb its link and mass, and
    ``emg.source`` a path or ``synthetic:N``."""
    units = f.aan if isinstance(f.aan, list) else [] if f.aan is None else [f.aan]
    for k, u in enumerate(units):
        where = f"{source}: aan" + (f"[{k}]" if isinstance(f.aan, list) else "")
        if u.enabled and f.emg is None:
            raise ScenarioError(f"{where}: [aan] needs an [emg] source")
        if u.combine == "direction" and not (u.agonist and u.antagonist):
            raise ScenarioError(f'{where}: combine = "direction" needs agonist and antagonist')
    if f.emg is not None:
        synthetic_subject(f.emg.source, source)
        if f.emg.source == PERSON_EMG and f.person is None:
            raise ScenarioError(f'{source}: emg.source = "person" needs a [person]')
    if f.person is not None:
        for k, limb in enumerate(f.person.limbs):
            for key in ("link", "mass"):
                if getattr(limb, key) is None:
                    raise ScenarioError(f"{source}: person.limbs[{k}]: {key!r}")
    tr = f.trajectory
    if tr.kind == "fourier":
        if not (tr.offset_deg and tr.a and tr.b):
            raise ScenarioError(f'{source}: trajectory: kind = "fourier" needs offset_deg, a and b')
        check_period(tr.period_s, f.controller.rate_hz, f"{source}: trajectory.period_s")
    h = f.human
    if h is None:
        return
    if (h.joints or h.gains) and len(h.joints) != len(h.gains):
        raise ScenarioError(
            f"{source}: human: joints and gains: one gain per joint, got "
            f"{len(h.joints)} and {len(h.gains)}"
        )
    for k, limb in enumerate(h.limbs):
        for key in ("link", "mass"):
            if getattr(limb, key) is None:
                raise ScenarioError(f"{source}: human.limbs[{k}]: {key!r}")


@dataclass
class Scenario:
    """A parsed, checked scenario. ``raw`` holds every table with the defaults filled in."""

    name: str
    raw: dict[str, Any]
    source: str = ""
    base_dir: Path = field(default_factory=Path.cwd)

    @property
    def duration(self) -> float:
        return float(self.raw["scenario"]["duration"])

    @property
    def aan(self) -> bool:
        return bool(self.aan_units)

    @property
    def aan_units(self) -> list[dict[str, Any]]:
        """The enabled ``[aan]`` tables (one, or several ``[[aan]]``), in order."""
        a = self.raw.get("aan", [])
        return [u for u in (a if isinstance(a, list) else [a]) if u["enabled"]]

    def lead_joint(self, n: int) -> int:
        """The joint the logs' summary columns (``lambda``, ``assist``) follow, 0-based, on a
        model of ``n`` joints: the first adapted joint, else the last joint (as the engine's
        ``AanController::lead``)."""
        units = self.aan_units
        return units[0]["joint"] - 1 if units else n - 1

    @property
    def law(self) -> str:
        """``[controller] law``: a built-in law's name, or ``python:MODULE:CLASS``."""
        return self.raw["controller"]["law"]

    def law_params(self, per_joint: bool | None = None) -> list[str]:
        """The built-in law's parameters (keys of ``[controller]``; none for a Python law),
        only the per-joint ones or only the single numbers when ``per_joint`` says so."""
        if is_python(self.law):
            return []
        return [
            p["name"]
            for p in BUILT_IN[self.law]["params"]
            if per_joint is None or p["per_joint"] == per_joint
        ]

    def full_lambda(self, n: int) -> np.ndarray:
        """``Λ``'s full-assistance value per joint, for a law that has one (``lambda``); NaN
        for a law without."""
        if "lambda" in self.law_params():
            return self.vector("controller", "lambda", n)
        return np.full(n, np.nan)

    @property
    def has_emg(self) -> bool:
        return "emg" in self.raw

    def path(self, value: str) -> str:
        """A bundled name stays; a relative path is taken from the scenario's folder."""
        if value in ("paper",) or value.startswith("synthetic:"):
            return value
        p = Path(value)
        return str(p if p.is_absolute() else self.base_dir / p)

    @classmethod
    def load(cls, name_or_path: str | os.PathLike) -> Scenario:
        """A bundled scenario by name, or a scenario file."""
        s = str(name_or_path)
        if s in BUNDLED_SCENARIOS:
            res = resources.files("aanexo.data").joinpath("scenarios", f"{s}.toml")
            return cls.from_text(res.read_text("utf-8"), source=s, base_dir=Path.cwd())
        p = Path(s)
        if p.suffix.lower() != ".toml":
            raise ScenarioError(
                f"{s}: expected a .toml scenario file or a bundled scenario "
                f"({', '.join(BUNDLED_SCENARIOS)})"
            )
        text = read_text(p, ScenarioError, "a scenario file")
        return cls.from_text(text, source=str(p), base_dir=p.resolve().parent)

    @classmethod
    def from_text(cls, text: str, source: str = "<text>", base_dir: Path | None = None) -> Scenario:
        data = parse_toml(text, source, ScenarioError)
        if "links" in data and "scenario" not in data:
            raise ScenarioError(
                f"{source}: this is a model file ([[links]]), not a scenario (a scenario has "
                "[scenario] and names its model in [model] controller = ...)"
            )
        raw = cls._validate(data, source)
        return cls(raw["scenario"]["name"], raw, source, base_dir or Path.cwd())

    @staticmethod
    def _validate(data: dict, source: str, given=None) -> dict:
        """The file's tables, checked, with every default filled in (the tables left out of the
        file that have no defaults stay out). ``given``: the ``[controller]`` keys the user set,
        when ``data`` has the defaults in already (the file's own keys otherwise)."""
        if isinstance(data.get("disturbance"), dict):  # one [disturbance] is one of [[...]]
            data = {**data, "disturbance": [data["disturbance"]]}
        f = decode(data, ScenarioFile, source, ScenarioError)
        _check(f, source)
        _check_law(given if given is not None else data.get("controller", {}), f, source)
        raw = {k: v for k, v in as_dict(f).items() if v is not None}
        # [controller] keeps the chosen law's parameters only (the others have no meaning).
        own = _own_params(f.controller.law)
        raw["controller"] = {
            k: v for k, v in raw["controller"].items() if k in CONTROLLER_KEYS or k in own
        }
        return raw

    def with_overrides(self, overrides: dict[str, Any]) -> Scenario:
        """A copy with keys set by dotted path (``controller.theta``, ``disturbance.0.amplitude``,
        ``controller.law``, ``controller.params.stiffness``), checked as if the file had said so.
        Another ``controller.law`` takes its own parameters (its defaults unless set too): the
        previous law's are dropped."""
        import copy

        data = copy.deepcopy(self.raw)
        for path, value in overrides.items():
            parts = path.split(".")
            node: Any = data
            for k, part in enumerate(parts[:-1]):
                key: Any = int(part) if isinstance(node, list) and part.isdigit() else part
                if k == 0 and key in OPTIONAL_TABLES and key not in data:
                    # A table the scenario leaves out, begun by --set (its other keys take
                    # their defaults, or the check names what it still needs).
                    data[key] = {}
                try:
                    node = node[key]
                except (KeyError, IndexError, TypeError):
                    where = ".".join(parts[: k + 1])
                    raise ScenarioError(f"{self.source}: --set {path}: no [{where}]") from None
            last = parts[-1]
            # A Python law's own keys, any law's parameter (checked against the law chosen),
            # and any key of an optional table.
            free = (
                parts[:-1] == ["controller", "params"]
                or (parts[:-1] == ["controller"] and last in ALL_LAW_PARAMS)
                or (
                    len(parts) == 2
                    and parts[0] in OPTIONAL_TABLES
                    and last in OPTIONAL_TABLES[parts[0]].__struct_fields__
                )
            )
            if not isinstance(node, dict) or (last not in node and not free):
                raise ScenarioError(f"{self.source}: --set {path}: no such key")
            node[last] = value
        law = overrides.get("controller.law")
        if isinstance(law, str) and not is_python(law):
            # A built-in law chosen over a Python one: the Python law's [controller.params] go
            # with it (as another built-in law's parameters do), unless set here too (refused).
            if not any(p.split(".")[:2] == ["controller", "params"] for p in overrides):
                data["controller"]["params"] = {}
        for body in data.values():
            for row in body if isinstance(body, list) else [body]:
                for k in [k for k, v in row.items() if v is None]:
                    del row[k]  # defaults of "not given"
        given = [p.split(".")[1] for p in overrides if p.startswith("controller.")]
        raw = self._validate(data, f"{self.source} (with --set)", given)
        return Scenario(raw["scenario"]["name"], raw, self.source, self.base_dir)

    def check_joints(self, n: int) -> None:
        """What needs the controller's model, of ``n`` joints (the file alone cannot say): every
        per-joint setting has ``n`` values, the trajectory ``n`` joints, and every joint a table
        names (``[aan]``, ``[[disturbance]]``, ``[human]``) is one of the model's. (A limb's
        link is the plant's to refuse, which may be another model.)
        :func:`aanexo.assemble.build` calls it before it builds anything."""
        person = [("person", k) for k in PERSON_PER_JOINT if self.raw.get("person", {}).get(k)]
        laws = [("controller", k) for k in self.law_params(per_joint=True)]
        for table, key in PER_JOINT + laws + person:
            if table in self.raw:
                self.vector(table, key, n)
        tr = self.raw["trajectory"]
        if tr["kind"] == "fourier":
            a, b = np.asarray(tr["a"], dtype=float), np.asarray(tr["b"], dtype=float)
            if len(tr["offset_deg"]) != n or a.ndim != 2 or a.shape[0] != n or b.shape != a.shape:
                raise ScenarioError(
                    f"{self.source}: trajectory: offset_deg, a and b need {n} rows (one per "
                    f"joint) of as many harmonics, got {len(tr['offset_deg'])}, {a.shape} and "
                    f"{b.shape}"
                )
        else:
            for key in ("v_max", "a_max"):
                self.vector("trajectory", key, n)
            way = np.asarray(tr["waypoints_deg"], dtype=object)
            if way.ndim != 2 or way.shape[1] != n:
                raise ScenarioError(
                    f"{self.source}: trajectory.waypoints_deg: expected rows of {n} angles, "
                    f"got {tr['waypoints_deg']}"
                )
        named = [
            (
                ("aan" if isinstance(self.raw.get("aan"), dict) else f"aan[{k}]") + ".joint",
                u["joint"],
            )
            for k, u in enumerate(self.aan_units)
        ]
        named += [
            (f"disturbance[{k}].joint", d["joint"])
            for k, d in enumerate(self.raw.get("disturbance", []))
        ]
        h = self.raw.get("human", {})
        if h.get("joints"):
            named += [(f"human.joints[{k}]", j) for k, j in enumerate(h["joints"])]
        elif h.get("gain", 0.0) != 0:
            named.append(("human.joint", h.get("joint", 4)))
        for where, j in named:
            if not 1 <= j <= n:
                raise ScenarioError(f"{self.source}: {where}: must be in 1..{n}, got {j}")

    def vector(self, table: str, key: str, n: int) -> np.ndarray:
        """A per-joint setting: an array of ``n`` numbers, or one number for all joints."""
        v = self.raw[table][key]
        arr = np.asarray(v if isinstance(v, list) else [v] * n, dtype=float)
        if arr.shape != (n,) or not np.isfinite(arr).all():
            raise ScenarioError(
                f"{self.source}: {table}.{key}: expected {n} numbers (one per joint), got {v}"
            )
        return arr


def to_toml(raw: dict[str, Any]) -> str:
    """A scenario's tables (defaults filled in) as TOML text that loads back to the same."""
    return dump_toml(raw)
