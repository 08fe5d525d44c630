"""Study files: a base scenario and the axes to vary (``docs/study.md``).

A study expands into runs ``0 … N−1``: every point of the full factorial over the ``[[grid]]``
axes, times ``runs`` draws of the ``[[random]]`` axes and of the ``[plant]`` perturbation. Run
``id`` is grid point ``id // runs`` with draw ``id % runs``; draw ``d`` comes from
``numpy.random.default_rng([seed, d])``, so every grid point sees the same draws (common random
numbers: a sweep compares like with like), and a run is reproducible from the file and its id.
A run is a set of scenario overrides (dotted keys, as ``aanexo run --set``): nothing else.
"""

from __future__ import annotations

import hashlib
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

import msgspec
import numpy as np

from aanexo._files import (
    FINITE,
    Table,
    decode,
    described,
    dump_toml,
    integer,
    number,
    parse_toml,
    read_text,
)
from aanexo.errors import AanexoError
from aanexo.laws import LawError
from aanexo.scenario import BUNDLED_SCENARIOS, Scenario, ScenarioError


class StudyError(AanexoError):
    """A study that cannot run: the message names the file and the axis or key."""


Metric = Literal["error", "torque"]

# --- the schema: one Table per table of the file ----------------------------------------------

#: The values of an axis: at least one.
Values = described(list[Any], expected="a non-empty array", min_length=1)


class StudyTable(Table):
    scenario: described(str, missing="NAME or PATH")
    name: str | None = None
    runs: integer(ge=1, expected="an integer ≥ 1") = 1
    seed: integer(ge=0, expected="an integer ≥ 0") = 0
    set: described(dict[str, Any], expected='a table of { "dotted.key" = value }') = {}


class GridAxis(Table):
    key: str
    values: Values


class Uniform(Table, tag="uniform", tag_field="dist"):
    key: str
    low: FINITE
    high: FINITE


class Normal(Table, tag="normal", tag_field="dist"):
    key: str
    mean: FINITE
    sd: number(gt=0)


class Lognormal(Table, tag="lognormal", tag_field="dist"):
    """``mean`` and ``sigma`` of the underlying normal, as numpy's."""

    key: str
    mean: FINITE
    sigma: number(gt=0)


class Choice(Table, tag="choice", tag_field="dist"):
    key: str
    values: Values


#: A ``[[random]]`` axis, by its ``dist``.
RandomAxis = Uniform | Normal | Lognormal | Choice


class CriterionTable(Table):
    metric: Metric
    name: described(str, expected="letters, digits and _ only", pattern=r"^\w+$") | None = None
    joint: int | list[int] | None = None
    min: FINITE = -math.inf
    max: FINITE = math.inf


class OutputTable(Table):
    series: list[int] = []
    failures: bool = True
    decimate: integer(ge=1, expected="an integer ≥ 1") = 10
    envelope_s: number(gt=0) = 0.5


class PlantTable(Table):
    rho: number(ge=0, lt=1, expected="0 ≤ rho < 1") = 0.2


class BenchTable(Table):
    """``[bench]``: the axes the bench report reads (:mod:`aanexo.study.bench`)."""

    law: str = "controller.law"
    person: str = "person"
    task: str | None = None
    joint: integer(ge=1, expected="a joint, 1-based") = 4


class StudyFile(Table, kw_only=True):
    study: described(StudyTable, missing="scenario = NAME or PATH")
    criteria: list[CriterionTable] | None = None
    output: OutputTable = msgspec.field(default_factory=OutputTable)
    plant: PlantTable | None = None
    grid: list[GridAxis] = []
    random: list[RandomAxis] = []
    bench: BenchTable | None = None


def _label(table: str, k: int, entry: Any) -> str | None:
    """An axis or a criterion as the study's messages name it: ``[[grid]] 1 (controller.theta)``."""
    if table not in ("grid", "random", "criteria"):
        return None
    key = entry.get("key", "?") if isinstance(entry, dict) else "?"
    return f"[[{table}]] {k + 1}" + (f" ({key})" if table != "criteria" else "")


@dataclass
class Axis:
    """One thing varied: a scenario key and its values (grid) or distribution (random). A grid
    axis whose values are tables sets several keys together (``sets``): its ``key`` names the
    results' column, each value is the table's ``label`` (or its keys and values)."""

    label: str  # "[[grid]] 1 (controller.theta)", for errors
    key: str
    kind: str  # "grid" | "random"
    values: list = field(default_factory=list)
    dist: str = ""
    params: dict = field(default_factory=dict)
    sets: dict[str, dict[str, Any]] | None = None

    def assign(self, value: Any) -> dict[str, Any]:
        """The scenario overrides of one of the axis's values."""
        return dict(self.sets[value]) if self.sets is not None else {self.key: value}

    def draw(self, rng: np.random.Generator) -> Any:
        p = self.params
        if self.dist == "uniform":
            return float(rng.uniform(p["low"], p["high"]))
        if self.dist == "normal":
            return float(rng.normal(p["mean"], p["sd"]))
        if self.dist == "lognormal":
            return float(rng.lognormal(p["mean"], p["sigma"]))
        return p["values"][int(rng.integers(len(p["values"])))]


@dataclass
class Criterion:
    """A pass/fail bound on a metric over the whole run: every value of ``metric`` (``error``
    or ``torque``) on ``joints`` (1-based) within ``[low, high]``."""

    name: str
    metric: str
    joints: list[int]
    low: float
    high: float

    def check(self, lo: np.ndarray, hi: np.ndarray) -> str:
        """``""`` when met, else what broke it (``lo``/``hi``: per-joint min and max)."""
        bad = []
        for j in self.joints:
            a, b = lo[j - 1], hi[j - 1]
            if not (np.isfinite(a) and np.isfinite(b)) or a < self.low or b > self.high:
                bad.append(f"{self.metric} j{j} [{a:.4g}, {b:.4g}]")
        return "; ".join(bad) + (f" not in [{self.low:g}, {self.high:g}]" if bad else "")


@dataclass
class Study:
    """A parsed, checked study file."""

    name: str
    source: str
    text: str
    base: Scenario
    runs: int
    seed: int
    fixed: dict[str, Any]
    grid: list[Axis]
    random: list[Axis]
    plant_rho: float | None
    criteria: list[Criterion]
    series_ids: list[int]
    series_failures: bool
    decimate: int
    envelope_s: float
    base_dir: Path  # where the study file's relative paths start
    #: ``[bench]``: the law, person and task axes, and the index's joint (None: no bench).
    bench: dict[str, Any] | None = None

    # --- the plan ---------------------------------------------------------------------------
    @property
    def grid_points(self) -> int:
        return math.prod(len(a.values) for a in self.grid)

    @property
    def n_runs(self) -> int:
        return self.grid_points * self.runs

    @property
    def axes(self) -> list[Axis]:
        return self.grid + self.random

    @property
    def parameter_keys(self) -> list[str]:
        """The columns a run's parameters fill, in order."""
        keys = [a.key for a in self.axes]
        if self.plant_rho is not None:
            keys += ["model.seed"]
        return keys

    def overrides(self, run_id: int) -> dict[str, Any]:
        """Run ``run_id``'s scenario overrides: the fixed ones, its grid point, its draw."""
        return self._plan(run_id)[0]

    def parameters(self, run_id: int) -> dict[str, Any]:
        """Run ``run_id``'s value of each of :attr:`parameter_keys` (a grid axis of tables: the
        table's label)."""
        return self._plan(run_id)[1]

    def _plan(self, run_id: int) -> tuple[dict[str, Any], dict[str, Any]]:
        if not 0 <= run_id < self.n_runs:
            last = self.n_runs - 1
            raise StudyError(f"{self.source}: run {run_id}: the study has runs 0..{last}")
        g, d = divmod(run_id, self.runs)
        out = dict(self.fixed)
        params: dict[str, Any] = {}
        sizes = [len(a.values) for a in self.grid]
        for axis, k in zip(self.grid, _digits(g, sizes), strict=True):
            params[axis.key] = axis.values[k]
            out.update(axis.assign(axis.values[k]))
        rng = np.random.default_rng([self.seed, d])
        for axis in self.random:
            params[axis.key] = out[axis.key] = axis.draw(rng)
        if self.plant_rho is not None:
            out["model.uncertainty"] = "parameters"
            out["model.rho"] = self.plant_rho
            params["model.seed"] = out["model.seed"] = int(rng.integers(0, 2**31 - 1))
        return out, params

    def scenario(self, run_id: int) -> Scenario:
        """Run ``run_id``'s scenario."""
        return self.scenario_for(self.overrides(run_id))

    def scenario_for(self, overrides: dict[str, Any]) -> Scenario:
        try:
            return self.base.with_overrides(overrides)
        except ScenarioError as e:
            raise StudyError(self._blame(str(e), overrides)) from None

    def _blame(self, message: str, overrides: dict[str, Any]) -> str:
        for axis in self.axes:
            if axis.key in message:
                return f"{self.source}: {axis.label}: {message}"
        for key in self.fixed:
            if key in message:
                return f"{self.source}: study.set {key}: {message}"
        return f"{self.source}: {message}"

    def plant_notes(self) -> list[str]:
        """The base plant's links whose inertia is not a physical body's (``[plant]`` only)."""
        from aanexo.model import load_model

        m = self.base.raw["model"]
        return load_model(self.base.path(m["plant"] or m["controller"])).unphysical_links()

    @property
    def digest(self) -> str:
        """What identifies the study's runs: its file and its base scenario, as run."""
        h = hashlib.sha256(self.text.encode())
        h.update(dump_toml(self.base.raw).encode())
        return h.hexdigest()[:16]

    # --- checks before any run --------------------------------------------------------------
    def check(self) -> None:
        """Every run's overrides are keys of the scenario with values of the right type, every
        plant draw is a physical body, and each axis's extreme values build a runnable loop:
        otherwise a :class:`StudyError` naming the axis, before anything runs."""
        from aanexo.assemble import build, controller_model, plant_model

        for axis in self.axes:  # each axis alone first: the error names it, whatever the rest
            probe = axis.values[0] if axis.kind == "grid" else axis.draw(np.random.default_rng(0))
            self._alone(axis, probe)
        controller = None
        for run_id in range(self.n_runs):
            sc = self.scenario(run_id)
            if self.plant_rho is not None:
                controller = controller or controller_model(sc)
                try:
                    plant_model(sc, controller)
                except (ScenarioError, ValueError) as e:
                    raise StudyError(f"{self.source}: [plant] (run {run_id}): {e}") from None
        for axis in self.axes:
            values = [self.parameters(r)[axis.key] for r in range(0, self.n_runs)]
            for v in _extremes(values):
                sc = self._alone(axis, v)
                try:
                    build(sc)
                except (ScenarioError, LawError, ValueError) as e:
                    raise StudyError(f"{self.source}: {axis.label}: value {v!r}: {e}") from None

    def _alone(self, axis: Axis, value: Any) -> Scenario:
        try:
            return self.base.with_overrides({**self.fixed, **axis.assign(value)})
        except ScenarioError as e:
            raise StudyError(f"{self.source}: {axis.label}: {e}") from None


def _digits(g: int, sizes: list[int]) -> list[int]:
    """Grid point ``g`` as one index per grid axis (the first axis varies slowest)."""
    out = []
    for size in reversed(sizes):
        g, k = divmod(g, size)
        out.append(k)
    return out[::-1]


def _extremes(values: list) -> list:
    """The values worth building: the smallest and largest number, or each distinct value."""
    if all(isinstance(v, int | float) and not isinstance(v, bool) for v in values):
        return sorted({min(values), max(values)})
    seen: list = []
    for v in values:
        if v not in seen:
            seen.append(v)
    return seen[:20]


#: Studies shipped with aanexo (``data/studies/``), by name.
BUNDLED_STUDIES = ("paper-smc-robustness", "theta-sweep", "cohort", "aan-bench")


def bundled_text(name: str) -> str:
    from importlib import resources

    return resources.files("aanexo.data").joinpath("studies", f"{name}.toml").read_text("utf-8")


def load(path: str | Path) -> Study:
    """Read a study file (``.toml``), or a bundled study by name (:data:`BUNDLED_STUDIES`)."""
    if str(path) in BUNDLED_STUDIES:
        return parse(bundled_text(str(path)), f"{path}.toml", Path.cwd())
    p = Path(path)
    if p.suffix.lower() != ".toml":
        raise StudyError(
            f"{p}: expected a .toml study file or a bundled study ({', '.join(BUNDLED_STUDIES)})"
        )
    text = read_text(p, StudyError, "a study file")
    return parse(text, str(p), p.resolve().parent)


def parse(text: str, source: str = "<study>", base_dir: Path | None = None) -> Study:
    """A study from its TOML text; paths in it are relative to ``base_dir``.

    The file is decoded into its schema, then what the schema cannot say is checked here: the
    base scenario loads, the axes vary different keys, ``[plant]`` is not varied as well, draws
    need something random, the criteria's joints are the model's and ``output.series`` names
    runs of the study."""
    base_dir = base_dir or Path.cwd()
    f = decode(parse_toml(text, source, StudyError), StudyFile, source, StudyError, _label)
    st = f.study
    name_or_path = st.scenario
    if name_or_path not in BUNDLED_SCENARIOS and not Path(name_or_path).is_absolute():
        name_or_path = str(base_dir / name_or_path)
    try:
        base = Scenario.load(name_or_path)
    except ScenarioError as e:
        raise StudyError(f"{source}: study.scenario: {e}") from None
    if name_or_path in BUNDLED_SCENARIOS:
        # A bundled scenario has no folder: the study's paths (a recording, a model, a Python
        # law's .py file) are the study file's, on this machine and on every worker alike.
        base.base_dir = base_dir
    fixed = st.set

    grid = [_grid_axis(k, g, source) for k, g in enumerate(f.grid)]
    rand = []
    for k, r in enumerate(f.random):
        label = _label("random", k, {"key": r.key})
        params = {n: getattr(r, n) for n in r.__struct_fields__ if n != "key"}
        if isinstance(r, Uniform) and not r.low < r.high:
            raise StudyError(f"{source}: {label}: expected low < high")
        dist = r.__struct_config__.tag
        rand.append(Axis(label, r.key, "random", dist=dist, params=params))

    keys = [a.key for a in grid + rand] + [
        k for a in grid if a.sets for k in {k for v in a.sets.values() for k in v}
    ]
    dup = {k for k in keys if keys.count(k) > 1} | (set(keys) & set(fixed))
    if dup:
        raise StudyError(f"{source}: {sorted(dup)[0]} is varied twice")

    plant_rho = None if f.plant is None else f.plant.rho
    if plant_rho is not None:
        clash = {"model.uncertainty", "model.rho", "model.seed"} & set(keys + list(fixed))
        if clash:
            raise StudyError(f"{source}: [plant] sets {sorted(clash)[0]}; do not vary it as well")
    if not rand and plant_rho is None and st.runs != 1:
        raise StudyError(
            f"{source}: study.runs: {st.runs} draws of nothing random (no [[random]], no [plant])"
        )

    from aanexo.model import ModelError, load_model

    try:
        n_joints = load_model(base.path(base.raw["model"]["controller"])).dof
    except ModelError as e:
        raise StudyError(f"{source}: study.scenario: {e}") from None
    criteria = _criteria(f.criteria, source, n_joints)
    out = f.output
    name = st.name if st.name is not None else Path(source).stem if source != "<study>" else "study"
    study = Study(
        name,
        source,
        text,
        base,
        st.runs,
        st.seed,
        dict(fixed),
        grid,
        rand,
        plant_rho,
        criteria,
        list(out.series),
        out.failures,
        out.decimate,
        out.envelope_s,
        base_dir,
        _bench(f.bench, grid, source, n_joints),
    )
    bad = [i for i in study.series_ids if not 0 <= i < study.n_runs]
    if bad:
        raise StudyError(f"{source}: output.series: run {bad[0]} not in 0..{study.n_runs - 1}")
    return study


def _bench(b: BenchTable | None, grid: list[Axis], source: str, n: int) -> dict | None:
    """``[bench]`` checked: its law and person axes (and task, if named) are grid axes, the
    person axis sets its values together, the joint is the model's."""
    if b is None:
        return None
    keys = {a.key: a for a in grid}
    for name in ("law", "person", "task"):
        key = getattr(b, name)
        if key is not None and key not in keys:
            raise StudyError(f"{source}: bench.{name}: {key!r} is not a [[grid]] axis's key")
    if keys[b.person].sets is None:
        raise StudyError(
            f"{source}: bench.person: the axis {b.person!r} must set tables of person keys"
        )
    if not 1 <= b.joint <= n:
        raise StudyError(f"{source}: bench.joint: expected 1..{n}, got {b.joint}")
    return {"law": b.law, "person": b.person, "task": b.task, "joint": b.joint}


def _grid_axis(k: int, g: GridAxis, source: str) -> Axis:
    """A ``[[grid]]`` axis: values, or tables of dotted keys set together (each with an
    optional ``label``, the results' value; otherwise its keys and values)."""
    label = _label("grid", k, {"key": g.key})
    tables = [v for v in g.values if isinstance(v, dict)]
    if not tables:
        return Axis(label, g.key, "grid", list(g.values))
    if len(tables) != len(g.values):
        raise StudyError(f"{source}: {label}: values: all tables or none")
    sets: dict[str, dict[str, Any]] = {}
    for v in tables:
        keys = {key: x for key, x in v.items() if key != "label"}
        if not keys:
            raise StudyError(f"{source}: {label}: a value's table sets no key")
        name = str(v.get("label") or ", ".join(f"{key}={x}" for key, x in keys.items()))
        if name in sets:
            raise StudyError(f"{source}: {label}: two values labelled {name!r}")
        sets[name] = keys
    return Axis(label, g.key, "grid", list(sets), sets=sets)


def _criteria(given: list[CriterionTable] | None, source: str, n: int) -> list[Criterion]:
    """``[[criteria]]``: by default the paper's bounds, ±5e-2 rad and ±5 N·m on every joint."""
    if given is None:
        every = list(range(1, n + 1))
        return [
            Criterion("error", "error", every, -0.05, 0.05),
            Criterion("torque", "torque", every, -5.0, 5.0),
        ]
    out = []
    for k, c in enumerate(given):
        where = f"{source}: [[criteria]] {k + 1}"
        joint = list(range(1, n + 1)) if c.joint is None else c.joint
        joints = joint if isinstance(joint, list) else [joint]
        if not joints or not all(1 <= j <= n for j in joints):
            raise StudyError(f"{where}: joint: expected joints in 1..{n}, got {joint!r}")
        if not c.min < c.max:
            raise StudyError(f"{where}: expected min < max")
        default = c.metric + ("" if len(joints) == n else "_j" + "".join(map(str, joints)))
        name = default if c.name is None else c.name
        out.append(Criterion(name, c.metric, joints, c.min, c.max))
    names = [c.name for c in out]
    if len(set(names)) != len(names):
        raise StudyError(f"{source}: [[criteria]]: two criteria named the same (give each a name)")
    return out
