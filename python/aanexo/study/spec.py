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
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from aanexo._files import read_text
from aanexo.errors import AanexoError
from aanexo.scenario import BUNDLED_SCENARIOS, Scenario, ScenarioError


class StudyError(AanexoError):
    """A study that cannot run: the message names the file and the axis or key."""


DISTRIBUTIONS = {
    "uniform": ("low", "high"),
    "normal": ("mean", "sd"),
    "lognormal": ("mean", "sigma"),  # of the underlying normal, as numpy's
    "choice": ("values",),
}
METRICS = ("error", "torque")
TABLES = {
    "study": {"name", "scenario", "runs", "seed", "set"},
    "criteria": None,  # an array of tables, checked on its own
    "output": {"series", "failures", "decimate", "envelope_s"},
    "plant": {"rho"},
    "grid": None,
    "random": None,
}


@dataclass
class Axis:
    """One thing varied: a scenario key and its values (grid) or distribution (random)."""

    label: str  # "[[grid]] 1 (controller.theta)", for errors
    key: str
    kind: str  # "grid" | "random"
    values: list = field(default_factory=list)
    dist: str = ""
    params: dict = field(default_factory=dict)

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
        if not 0 <= run_id < self.n_runs:
            last = self.n_runs - 1
            raise StudyError(f"{self.source}: run {run_id}: the study has runs 0..{last}")
        g, d = divmod(run_id, self.runs)
        out = dict(self.fixed)
        sizes = [len(a.values) for a in self.grid]
        for axis, k in zip(self.grid, _digits(g, sizes), strict=True):
            out[axis.key] = axis.values[k]
        rng = np.random.default_rng([self.seed, d])
        for axis in self.random:
            out[axis.key] = axis.draw(rng)
        if self.plant_rho is not None:
            out["model.uncertainty"] = "parameters"
            out["model.rho"] = self.plant_rho
            out["model.seed"] = int(rng.integers(0, 2**31 - 1))
        return out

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
        from aanexo.scenario import to_toml

        h = hashlib.sha256(self.text.encode())
        h.update(to_toml(self.base.raw).encode())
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
            values = [self.overrides(r)[axis.key] for r in range(0, self.n_runs)]
            for v in _extremes(values):
                sc = self._alone(axis, v)
                try:
                    build(sc)
                except (ScenarioError, ValueError) as e:
                    raise StudyError(f"{self.source}: {axis.label}: value {v!r}: {e}") from None

    def _alone(self, axis: Axis, value: Any) -> Scenario:
        try:
            return self.base.with_overrides({**self.fixed, axis.key: value})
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


def _number(v: Any, where: str) -> float:
    if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
        raise StudyError(f"{where}: expected a number, got {v!r}")
    return float(v)


def _keys(table: dict, allowed: set[str], where: str) -> None:
    for k in table:
        if k not in allowed:
            raise StudyError(f"{where}: unknown key '{k}' (expected: {', '.join(sorted(allowed))})")


#: Studies shipped with aanexo (``data/studies/``), by name.
BUNDLED_STUDIES = ("paper-smc-robustness", "theta-sweep", "cohort")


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
    """A study from its TOML text; paths in it are relative to ``base_dir``."""
    base_dir = base_dir or Path.cwd()
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as e:
        raise StudyError(f"{source}: invalid TOML: {e}") from None
    for k in data:
        if k not in TABLES:
            raise StudyError(f"{source}: unknown table [{k}] (expected: {', '.join(TABLES)})")
    st = data.get("study")
    if not isinstance(st, dict) or "scenario" not in st:
        raise StudyError(f"{source}: missing [study] scenario = NAME or PATH")
    _keys(st, TABLES["study"], f"{source}: [study]")
    name_or_path = str(st["scenario"])
    if name_or_path not in BUNDLED_SCENARIOS and not Path(name_or_path).is_absolute():
        name_or_path = str(base_dir / name_or_path)
    try:
        base = Scenario.load(name_or_path)
    except ScenarioError as e:
        raise StudyError(f"{source}: study.scenario: {e}") from None
    runs, seed = st.get("runs", 1), st.get("seed", 0)
    for key, v in (("runs", runs), ("seed", seed)):
        if isinstance(v, bool) or not isinstance(v, int) or v < (1 if key == "runs" else 0):
            raise StudyError(f"{source}: study.{key}: expected an integer ≥ {int(key == 'runs')}")
    fixed = st.get("set", {})
    if not isinstance(fixed, dict):
        raise StudyError(f'{source}: study.set: expected a table of {{ "dotted.key" = value }}')

    grid = []
    for k, g in enumerate(_array(data, "grid", source)):
        label = f"[[grid]] {k + 1} ({g.get('key', '?')})"
        _keys(g, {"key", "values"}, f"{source}: {label}")
        values = g.get("values")
        if "key" not in g or not isinstance(values, list) or not values:
            raise StudyError(f'{source}: {label}: expected key = "table.key" and values = [...]')
        grid.append(Axis(label, str(g["key"]), "grid", list(values)))

    rand = []
    for k, r in enumerate(_array(data, "random", source)):
        label = f"[[random]] {k + 1} ({r.get('key', '?')})"
        dist = r.get("dist", "")
        if "key" not in r or dist not in DISTRIBUTIONS:
            raise StudyError(
                f'{source}: {label}: expected key = "table.key" and dist = '
                f"{' | '.join(DISTRIBUTIONS)}"
            )
        need = DISTRIBUTIONS[dist]
        _keys(r, {"key", "dist", *need}, f"{source}: {label}")
        missing = [n for n in need if n not in r]
        if missing:
            raise StudyError(f"{source}: {label}: {dist} needs {', '.join(need)}")
        params: dict[str, Any] = {}
        if dist == "choice":
            if not isinstance(r["values"], list) or not r["values"]:
                raise StudyError(f"{source}: {label}: values: expected a non-empty array")
            params["values"] = list(r["values"])
        else:
            params = {n: _number(r[n], f"{source}: {label}: {n}") for n in need}
            a, b = params[need[0]], params[need[1]]
            if (dist == "uniform" and not a < b) or (dist != "uniform" and not b > 0):
                rule = "low < high" if dist == "uniform" else f"{need[1]} > 0"
                raise StudyError(f"{source}: {label}: expected {rule}")
        rand.append(Axis(label, str(r["key"]), "random", dist=dist, params=params))

    keys = [a.key for a in grid + rand]
    dup = {k for k in keys if keys.count(k) > 1} | (set(keys) & set(fixed))
    if dup:
        raise StudyError(f"{source}: {sorted(dup)[0]} is varied twice")

    plant_rho = None
    if "plant" in data:
        pl = data["plant"]
        _keys(pl, TABLES["plant"], f"{source}: [plant]")
        plant_rho = _number(pl.get("rho", 0.2), f"{source}: plant.rho")
        if not 0 <= plant_rho < 1:
            raise StudyError(f"{source}: plant.rho: expected 0 ≤ rho < 1, got {plant_rho}")
        clash = {"model.uncertainty", "model.rho", "model.seed"} & set(keys + list(fixed))
        if clash:
            raise StudyError(f"{source}: [plant] sets {sorted(clash)[0]}; do not vary it as well")
    if not rand and plant_rho is None and runs != 1:
        raise StudyError(
            f"{source}: study.runs: {runs} draws of nothing random (no [[random]], no [plant])"
        )

    from aanexo.model import ModelError, load_model

    try:
        n_joints = load_model(base.path(base.raw["model"]["controller"])).dof
    except ModelError as e:
        raise StudyError(f"{source}: study.scenario: {e}") from None
    criteria = _criteria(data.get("criteria"), source, n_joints)
    out = data.get("output", {})
    _keys(out, TABLES["output"], f"{source}: [output]")
    series = out.get("series", [])
    if not isinstance(series, list) or not all(isinstance(i, int) for i in series):
        raise StudyError(f"{source}: output.series: expected an array of run ids")
    decimate, env = out.get("decimate", 10), out.get("envelope_s", 0.5)
    if isinstance(decimate, bool) or not isinstance(decimate, int) or decimate < 1:
        raise StudyError(f"{source}: output.decimate: expected an integer ≥ 1")
    env = _number(env, f"{source}: output.envelope_s")
    if env <= 0:
        raise StudyError(f"{source}: output.envelope_s: must be > 0")
    name = str(st.get("name", Path(source).stem if source != "<study>" else "study"))
    study = Study(
        name,
        source,
        text,
        base,
        runs,
        seed,
        dict(fixed),
        grid,
        rand,
        plant_rho,
        criteria,
        list(series),
        bool(out.get("failures", True)),
        decimate,
        env,
        base_dir,
    )
    bad = [i for i in study.series_ids if not 0 <= i < study.n_runs]
    if bad:
        raise StudyError(f"{source}: output.series: run {bad[0]} not in 0..{study.n_runs - 1}")
    return study


def _array(data: dict, name: str, source: str) -> list[dict]:
    v = data.get(name, [])
    if not isinstance(v, list) or not all(isinstance(t, dict) for t in v):
        raise StudyError(f"{source}: [[{name}]]: expected an array of tables")
    return v


def _criteria(given, source: str, n: int) -> list[Criterion]:
    """``[[criteria]]``: by default the paper's bounds, ±5e-2 rad and ±5 N·m on every joint."""
    if given is None:
        every = list(range(1, n + 1))
        return [
            Criterion("error", "error", every, -0.05, 0.05),
            Criterion("torque", "torque", every, -5.0, 5.0),
        ]
    if not isinstance(given, list) or not all(isinstance(t, dict) for t in given):
        raise StudyError(f"{source}: [[criteria]]: expected an array of tables")
    out = []
    for k, c in enumerate(given):
        where = f"{source}: [[criteria]] {k + 1}"
        _keys(c, {"name", "metric", "joint", "min", "max"}, where)
        metric = c.get("metric")
        if metric not in METRICS:
            raise StudyError(f"{where}: metric: expected {' or '.join(METRICS)}, got {metric!r}")
        joint = c.get("joint", list(range(1, n + 1)))
        joints = joint if isinstance(joint, list) else [joint]
        if not joints or not all(isinstance(j, int) and 1 <= j <= n for j in joints):
            raise StudyError(f"{where}: joint: expected joints in 1..{n}, got {joint!r}")
        lo = _number(c.get("min", -math.inf), f"{where}: min") if "min" in c else -math.inf
        hi = _number(c.get("max", math.inf), f"{where}: max") if "max" in c else math.inf
        if not lo < hi:
            raise StudyError(f"{where}: expected min < max")
        default = metric + ("" if len(joints) == n else "_j" + "".join(map(str, joints)))
        name = str(c.get("name", default))
        if not name.replace("_", "").isalnum():
            raise StudyError(f"{where}: name: letters, digits and _ only, got {name!r}")
        out.append(Criterion(name, metric, joints, lo, hi))
    names = [c.name for c in out]
    if len(set(names)) != len(names):
        raise StudyError(f"{source}: [[criteria]]: two criteria named the same (give each a name)")
    return out
