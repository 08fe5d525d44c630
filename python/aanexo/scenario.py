"""Scenarios: everything one closed-loop run needs, as a TOML file (see ``docs/guide.md``).

Bundled: ``paper-smc`` (Section 5.1, no assistance), ``paper-aan-s1`` … ``paper-aan-s4``
(Section 5.2, with assistance, subjects 1–4), and ``shoulder-elbow-s1`` … ``-s4`` (the paper's
future work: shoulder and elbow adapted from four muscles). Paths inside a scenario file
(models, ``.fis``, recordings) are relative to the file.
"""

from __future__ import annotations

import os
import tomllib
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np

from aanexo._files import read_text
from aanexo.errors import AanexoError

PAPER_SCENARIOS = ("paper-smc", "paper-aan-s1", "paper-aan-s2", "paper-aan-s3", "paper-aan-s4")
#: The paper's future work: the shoulder and the elbow adapted, four muscles (docs/guide.md).
MULTI_JOINT_SCENARIOS = tuple(f"shoulder-elbow-s{k}" for k in range(1, 5))
BUNDLED_SCENARIOS = PAPER_SCENARIOS + MULTI_JOINT_SCENARIOS


class ScenarioError(AanexoError):
    """A scenario that cannot be run: the message names the file and the key."""


# The schema: table -> {key: (type, default)}; a default of REQUIRED must be given.
REQUIRED = object()
NUM = (int, float)
SCHEMA: dict[str, dict[str, tuple[Any, Any]]] = {
    "scenario": {"name": (str, REQUIRED), "description": (str, ""), "duration": (NUM, 90.0)},
    "model": {
        "controller": (str, "paper"),
        "plant": (str, ""),
        "uncertainty": (str, "scaled"),
        "rho": (NUM, 0.2),
        "seed": (int, 0),
    },
    "controller": {
        "rate_hz": (NUM, 1000.0),
        "lambda": (list, [15.0, 15.0, 15.0, 15.0]),
        "eta": (list, [4.0, 4.0, 4.0, 4.0]),
        "theta": (NUM, 0.5),
        "rho": (NUM, 0.2),
        "disturbance_bound": (list, [0.0, 0.0, 0.0, 0.5]),
    },
    "aan": {
        "enabled": (bool, True),
        "fis": (str, "paper"),
        "joint": (int, 4),
        "output": (int, 1),
        # Several muscles: the channels (labels or 0-based indices of the sEMG recording or
        # stream) that feed this joint, and how their efforts combine (docs/guide.md).
        "channels": (list, []),
        "combine": (str, "max"),
        "weights": (list, []),
        "agonist": (list, []),
        "antagonist": (list, []),
        "blend": (NUM, 0.05),
    },
    "trajectory": {
        "waypoints_deg": (list, [[0, 0, 0, 0], [0, 0, 0, 120], [0, 0, 0, 0]]),
        "v_max": (NUM, 0.24),
        "a_max": (NUM, 1.0),
        "dwell": (NUM, 0.0),
        "repeats": (int, 5),
    },
    "disturbance": {
        "joint": (int, 4),
        "amplitude": (NUM, 0.5),
        "period": (NUM, 2.0),
        "phase": (NUM, 0.0),
    },
    "emg": {
        "source": (str, REQUIRED),
        "channel": ((str, int), None),
        "seed": (int, 0),
        "fs": (NUM, 2000.0),
        "band": (list, [20.0, 150.0]),
        "window_s": (NUM, 0.2),
        "calibration_s": (NUM, 10.0),
        "stale_s": (NUM, 0.05),
        "rails": (list, []),
        "noise_floor": (NUM, 0.0),
        # synthetic:N only: the muscles to record (data/subjects.toml [muscles]); none: the
        # biceps alone, as the paper.
        "muscles": (list, []),
    },
    # The human's own torque gain·α in the flexion direction (SPEC §7): on one joint, or on
    # several (joints = [...], gains = [...], each driven by its adapted joint's effort).
    "human": {
        "gain": (NUM, 0.0),
        "joint": (int, 4),
        "joints": (list, []),
        "gains": (list, []),
        "limbs": (list, []),
    },
    "integrator": {"substeps": (int, 1)},
}
UNCERTAINTY = ("none", "scaled", "random", "parameters")
COMBINE = ("max", "mean", "weighted", "direction")


def _typename(t) -> str:
    if t is NUM:
        return "a number"
    if isinstance(t, tuple):
        return " or ".join(_typename(x) for x in t)
    return {str: "a string", int: "an integer", bool: "true or false", list: "an array"}[t]


def _check_type(value, t, where: str):
    types = t if isinstance(t, tuple) else (t,)
    if (isinstance(value, bool) and bool not in types) or not isinstance(value, types):
        raise ScenarioError(f"{where}: expected {_typename(t)}, got {type(value).__name__}")


def synthetic_subject(value: str, source: str) -> int | None:
    """The subject N of an ``emg.source`` of ``synthetic:N`` (None for a recording's path)."""
    if not value.startswith("synthetic:"):
        return None
    try:
        return int(value.split(":", 1)[1])
    except ValueError:
        raise ScenarioError(f"{source}: emg.source: expected synthetic:N, got {value}") from None


def _check_human(h: dict, source: str) -> None:
    """``[human]``: one gain per joint, and each limb a ``{ link, mass, com }`` of numbers."""
    joints, gains = h["joints"], h["gains"]
    if (joints or gains) and len(joints) != len(gains):
        raise ScenarioError(
            f"{source}: human: joints and gains: one gain per joint, got "
            f"{len(joints)} and {len(gains)}"
        )
    try:
        [(int(j), float(g)) for j, g in zip(joints, gains, strict=True)]
    except (TypeError, ValueError) as err:
        raise ScenarioError(f"{source}: human: joints and gains: {err}") from None
    for k, limb in enumerate(h["limbs"]):
        where = f"{source}: human.limbs[{k}]"
        if not isinstance(limb, dict) or set(limb) - {"link", "mass", "com"}:
            raise ScenarioError(f"{where}: expected {{ link, mass, com }}")
        try:  # as the plant reads them (aanexo.assemble.with_limbs)
            [float(c) for c in limb.get("com", [0.0, 0.0, 0.0])]
            int(limb["link"]), float(limb["mass"])
        except (KeyError, TypeError, ValueError) as err:
            raise ScenarioError(f"{where}: {err}") from None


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
        try:
            data = tomllib.loads(text)
        except tomllib.TOMLDecodeError as e:
            raise ScenarioError(f"{source}: invalid TOML: {e}") from None
        raw = cls._validate(data, source)
        return cls(raw["scenario"]["name"], raw, source, base_dir or Path.cwd())

    @staticmethod
    def _validate(data: dict, source: str) -> dict:
        unknown = [k for k in data if k not in SCHEMA]
        if unknown:
            raise ScenarioError(
                f"{source}: unknown table [{unknown[0]}] (expected: {', '.join(SCHEMA)})"
            )
        if "scenario" not in data:
            raise ScenarioError(f"{source}: missing table [scenario]")
        out: dict[str, Any] = {}
        optional = ("aan", "emg", "disturbance", "human")
        for table, keys in SCHEMA.items():
            if table not in data and table in optional:
                continue
            given = data.get(table, {})
            if table == "disturbance" or (table == "aan" and isinstance(given, list)):
                given_list = given if isinstance(given, list) else [given]
                out[table] = [
                    Scenario._table(g, keys, f"{source}: {table}[{k}]")
                    for k, g in enumerate(given_list)
                ]
                continue
            if not isinstance(given, dict):
                raise ScenarioError(f"{source}: [{table}] must be a table")
            out[table] = Scenario._table(given, keys, f"{source}: {table}")
        m = out["model"]
        if m["uncertainty"] not in UNCERTAINTY:
            raise ScenarioError(
                f"{source}: model.uncertainty: expected one of {', '.join(UNCERTAINTY)}, "
                f"got '{m['uncertainty']}'"
            )
        for key in ("duration",):
            if not out["scenario"][key] > 0:
                raise ScenarioError(f"{source}: scenario.{key}: must be > 0")
        if not out["controller"]["rate_hz"] > 0:
            raise ScenarioError(f"{source}: controller.rate_hz: must be > 0")
        if out["integrator"]["substeps"] < 1:
            raise ScenarioError(f"{source}: integrator.substeps: must be at least 1")
        units = out.get("aan", [])
        for k, u in enumerate(units if isinstance(units, list) else [units]):
            where = f"{source}: aan" + (f"[{k}]" if isinstance(units, list) else "")
            if u["enabled"] and "emg" not in out:
                raise ScenarioError(f"{where}: [aan] needs an [emg] source")
            if u["combine"] not in COMBINE:
                raise ScenarioError(
                    f"{where}.combine: expected one of {', '.join(COMBINE)}, got '{u['combine']}'"
                )
            for key in ("channels", "agonist", "antagonist"):
                if not all(isinstance(c, str | int) and not isinstance(c, bool) for c in u[key]):
                    raise ScenarioError(f"{where}.{key}: expected channel labels or indices")
            if u["combine"] == "direction" and not (u["agonist"] and u["antagonist"]):
                raise ScenarioError(f'{where}: combine = "direction" needs agonist and antagonist')
        if "emg" in out:
            synthetic_subject(out["emg"]["source"], source)
        if "human" in out:
            _check_human(out["human"], source)
        return out

    @staticmethod
    def _table(given: dict, keys: dict, where: str) -> dict:
        for k in given:
            if k not in keys:
                raise ScenarioError(f"{where}: unknown key '{k}' (expected: {', '.join(keys)})")
        out = {}
        for k, (t, default) in keys.items():
            if k in given:
                _check_type(given[k], t, f"{where}.{k}")
                out[k] = given[k]
            elif default is REQUIRED:
                raise ScenarioError(f"{where}.{k}: missing")
            else:
                out[k] = default
        return out

    def with_overrides(self, overrides: dict[str, Any]) -> Scenario:
        """A copy with keys set by dotted path (``controller.theta``, ``disturbance.0.amplitude``),
        checked as if the file had said so."""
        import copy

        data = copy.deepcopy(self.raw)
        for path, value in overrides.items():
            parts = path.split(".")
            node: Any = data
            for k, part in enumerate(parts[:-1]):
                key: Any = int(part) if isinstance(node, list) and part.isdigit() else part
                try:
                    node = node[key]
                except (KeyError, IndexError, TypeError):
                    where = ".".join(parts[: k + 1])
                    raise ScenarioError(f"{self.source}: --set {path}: no [{where}]") from None
            last = parts[-1]
            if not isinstance(node, dict) or last not in node:
                raise ScenarioError(f"{self.source}: --set {path}: no such key")
            node[last] = value
        for body in data.values():
            for row in body if isinstance(body, list) else [body]:
                for k in [k for k, v in row.items() if v is None]:
                    del row[k]  # defaults of "not given"
        raw = self._validate(data, f"{self.source} (with --set)")
        return Scenario(raw["scenario"]["name"], raw, self.source, self.base_dir)

    def vector(self, table: str, key: str, n: int) -> np.ndarray:
        """A per-joint setting: an array of ``n`` numbers, or one number for all joints."""
        v = self.raw[table][key]
        arr = np.asarray(v if isinstance(v, list) else [v] * n, dtype=float)
        if arr.shape != (n,) or not np.isfinite(arr).all():
            raise ScenarioError(
                f"{self.source}: {table}.{key}: expected {n} numbers (one per joint), got {v}"
            )
        return arr


def _toml_value(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, (int, float)):
        return repr(v)
    if isinstance(v, str):
        return '"' + v.replace("\\", "\\\\").replace('"', '\\"') + '"'
    if isinstance(v, list):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    if isinstance(v, dict):
        return "{ " + ", ".join(f"{k} = {_toml_value(x)}" for k, x in v.items()) + " }"
    raise TypeError(f"cannot write {type(v).__name__} as TOML")


def to_toml(raw: dict[str, Any]) -> str:
    """A scenario's tables (defaults filled in) as TOML text that loads back to the same."""
    lines: list[str] = []
    for table, body in raw.items():
        rows = body if isinstance(body, list) else [body]
        for row in rows:
            lines.append(f"[[{table}]]" if isinstance(body, list) else f"[{table}]")
            lines += [f"{k} = {_toml_value(v)}" for k, v in row.items() if v is not None]
            lines.append("")
    return "\n".join(lines)
