"""Fuzzy inference with MATLAB's semantics, and MATLAB's ``.fis`` files.

:class:`FuzzySystem` reads and writes the ``.fis`` files of MATLAB's Fuzzy Logic Toolbox and gives
MATLAB's numbers: Mamdani output sets sampled at ``NumSamplePoints`` (101) points and the centroid
taken as the plain sum ``Σ x μ / Σ μ`` over them. The inference runs in the Rust core.

Flags
-----
:meth:`FuzzySystem.evaluate` can return a flag word per evaluation, the OR of:

``FLAG_INPUT_OUT_OF_RANGE`` (1)
    an input was outside its variable's range; it was evaluated as given (as MATLAB does).
``FLAG_NO_RULE_FIRED`` (2)
    no rule fired; every output is the middle of its range (as MATLAB does).
``FLAG_INVALID_INPUT`` (4)
    an input was NaN or infinite (only from the Rust loop; Python raises instead).
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from importlib import resources
from pathlib import Path

import numpy as np

from aanexo import _core
from aanexo._files import read_text

FisError = _core.FisError
FLAG_INPUT_OUT_OF_RANGE = _core.FLAG_INPUT_OUT_OF_RANGE
FLAG_NO_RULE_FIRED = _core.FLAG_NO_RULE_FIRED
FLAG_INVALID_INPUT = _core.FLAG_INVALID_INPUT


@dataclass(frozen=True)
class MembershipFunction:
    name: str
    type: str
    params: tuple[float, ...]


@dataclass(frozen=True)
class Variable:
    name: str
    range: tuple[float, float]
    mfs: tuple[MembershipFunction, ...]

    def mf_index(self, name: str) -> int:
        for k, mf in enumerate(self.mfs):
            if mf.name == name:
                return k
        raise FisError(f"variable '{self.name}' has no membership function '{name}'")


@dataclass(frozen=True)
class Rule:
    """MATLAB's rule: MF indices per input and output (1-based, 0 = don't care, negative = NOT),
    a weight and the connection ``"and"`` or ``"or"``."""

    antecedent: tuple[int, ...]
    consequent: tuple[int, ...]
    weight: float
    connection: str


def _variables(raw) -> tuple[Variable, ...]:
    return tuple(
        Variable(name, tuple(rng), tuple(MembershipFunction(n, t, tuple(p)) for n, t, p in mfs))
        for name, rng, mfs in raw
    )


class FuzzySystem(_core.FuzzySystem):
    """A Mamdani or Sugeno fuzzy inference system.

    Examples
    --------
    >>> fis = FuzzySystem.paper()
    >>> [v.name for v in fis.inputs], fis.outputs[0].name
    (['error', 'effort'], 'lambda')
    >>> round(float(fis.evaluate([0.0, 90.0])[0]), 4)  # small error, high effort: low λ
    1.6927
    """

    __slots__ = ()

    @classmethod
    def paper(cls) -> FuzzySystem:
        """The paper's fuzzy system (SPEC §6, ``data/paper_aan.fis``)."""
        return cls(resources.files("aanexo.data").joinpath("paper_aan.fis").read_text("utf-8"))

    @classmethod
    def from_fis(cls, path: str | os.PathLike) -> FuzzySystem:
        """Read a MATLAB ``.fis`` file."""
        text = read_text(path, FisError, "a .fis file")
        try:
            return cls(text)
        except FisError as e:
            raise FisError(f"{path}: {e}") from None

    def to_fis(self, path: str | os.PathLike) -> None:
        """Write a MATLAB ``.fis`` file (reads back to the identical system)."""
        Path(path).write_text(self.to_fis_string(), encoding="utf-8")

    @property
    def inputs(self) -> tuple[Variable, ...]:
        return _variables(self._inputs())

    @property
    def outputs(self) -> tuple[Variable, ...]:
        return _variables(self._outputs())

    @property
    def rules(self) -> tuple[Rule, ...]:
        return tuple(
            Rule(tuple(a), tuple(c), w, "and" if conj else "or") for a, c, w, conj in self._rules()
        )

    def evaluate(self, x, *, flags: bool = False):
        """Evaluate at ``x`` of shape ``(n_inputs,)`` or ``(m, n_inputs)``.

        Returns outputs of shape ``(n_outputs,)`` or ``(m, n_outputs)``; with ``flags=True``
        also the flag words (an int, or shape ``(m,)``) described in the module docstring.
        """
        arr = np.asarray(x, dtype=float)
        n = self.n_inputs
        if arr.ndim not in (1, 2) or arr.shape[-1] != n:
            raise ValueError(f"x: expected shape ({n},) or (m, {n}), got {arr.shape}")
        rows = np.ascontiguousarray(arr.reshape(-1, n))
        bad = ~np.isfinite(rows).all(axis=1)
        if bad.any():
            raise ValueError(f"x: contains NaN or infinity (row {int(np.argmax(bad))})")
        y, f = self._evaluate_rows(rows)
        if arr.ndim == 1:
            return (y[0], int(f[0])) if flags else y[0]
        return (y, f) if flags else y

    def membership(self, variable: int | str, mf: int | str, x, *, output: bool = False):
        """Values of one membership function at ``x``; variables and MFs by index or name."""
        vars_ = self.outputs if output else self.inputs
        vi = variable if isinstance(variable, int) else self._var_index(vars_, variable)
        mi = mf if isinstance(mf, int) else vars_[vi].mf_index(mf)
        xs = np.asarray(x, dtype=float)
        return self._mf_values(vi, mi, xs.ravel().tolist(), output).reshape(xs.shape)

    def aggregate(self, x, output: int = 0):
        """The aggregated output set at ``x`` (Mamdani): ``(points, membership)``."""
        return self._aggregate(np.asarray(x, dtype=float).tolist(), output)

    def surface(
        self,
        i: int = 0,
        j: int = 1,
        n: int = 101,
        *,
        output: int = 0,
        fixed=None,
        xlim: tuple[float, float] | None = None,
        ylim: tuple[float, float] | None = None,
    ):
        """The control surface over inputs ``i`` and ``j`` (MATLAB's ``gensurf``).

        The other inputs are held at ``fixed`` (default: the middle of their ranges). Returns
        ``(X, Y, Z)`` of shape ``(n, n)``: ``X`` varies input ``i`` along columns, ``Y`` input
        ``j`` along rows, ``Z`` is output ``output``.
        """
        ins = self.inputs
        if not (0 <= i < len(ins) and 0 <= j < len(ins)) or i == j:
            raise ValueError(f"surface: need two different inputs among 0..{len(ins) - 1}")
        if not 0 <= output < self.n_outputs:
            raise ValueError(f"surface: output must be in 0..{self.n_outputs - 1}")
        if n < 2:
            raise ValueError("surface: n must be at least 2")
        base = np.array(
            [0.5 * (v.range[0] + v.range[1]) for v in ins] if fixed is None else fixed, dtype=float
        )
        xs = np.linspace(*(xlim or ins[i].range), n)
        ys = np.linspace(*(ylim or ins[j].range), n)
        X, Y = np.meshgrid(xs, ys)
        pts = np.tile(base, (n * n, 1))
        pts[:, i] = X.ravel()
        pts[:, j] = Y.ravel()
        Z = self.evaluate(pts)[:, output].reshape(n, n)
        return X, Y, Z

    def describe(self) -> str:
        """A readable description: methods, variables, MFs and the rules in words."""
        a, o, imp, agg, dfz = self.methods
        ins, outs = self.inputs, self.outputs
        lines = [
            f"fuzzy system {self.name!r}: {self.kind}, {len(ins)} inputs, {len(outs)} outputs,"
            f" {len(self.rules)} rules",
            f"and={a} or={o} implication={imp} aggregation={agg} defuzzification={dfz}"
            f" samples={self.num_samples}",
        ]
        for label, vars_ in (("input", ins), ("output", outs)):
            for k, v in enumerate(vars_, 1):
                lines.append(f"{label} {k} '{v.name}' range [{v.range[0]:g}, {v.range[1]:g}]")
                for mf in v.mfs:
                    params = " ".join(f"{p:g}" for p in mf.params)
                    lines.append(f"    {mf.name:<10} {mf.type}({params})")
        lines.append("rules")
        for k, r in enumerate(self.rules, 1):
            lines.append(f"  {k}. {self.rule_text(r, ins, outs)}")
        return "\n".join(lines)

    @staticmethod
    def rule_text(r: Rule, ins, outs) -> str:
        def term(v: Variable, idx: int) -> str:
            neg = " not" if idx < 0 else ""
            return f"{v.name} is{neg} {v.mfs[abs(idx) - 1].name}"

        cond = f" {r.connection} ".join(
            term(v, k) for v, k in zip(ins, r.antecedent, strict=True) if k != 0
        )
        then = ", ".join(term(v, k) for v, k in zip(outs, r.consequent, strict=True) if k != 0)
        return f"if {cond or 'anything'} then {then or 'nothing'} (weight {r.weight:g})"

    @staticmethod
    def _var_index(vars_, name: str) -> int:
        for k, v in enumerate(vars_):
            if v.name == name:
                return k
        raise FisError(f"no variable '{name}' (have: {', '.join(v.name for v in vars_)})")


def load_fis(spec: str | os.PathLike) -> FuzzySystem:
    """A fuzzy system from a ``.fis`` path or the bundled name ``"paper"``."""
    if str(spec) == "paper":
        return FuzzySystem.paper()
    return FuzzySystem.from_fis(spec)


def flag_messages(word: int, x, fis: FuzzySystem) -> list[str]:
    """What the flag word of one evaluation at ``x`` says, in words."""
    msgs = []
    if word & FLAG_INPUT_OUT_OF_RANGE:
        for v, xi in zip(fis.inputs, x, strict=True):
            if not v.range[0] <= xi <= v.range[1]:
                msgs.append(
                    f"input '{v.name}' = {xi:g} is outside its range "
                    f"[{v.range[0]:g}, {v.range[1]:g}]; evaluated as given"
                )
    if word & FLAG_NO_RULE_FIRED:
        msgs.append("no rule fired; outputs are the middle of their ranges")
    if word & FLAG_INVALID_INPUT:
        msgs.append("an input is NaN or infinite; outputs are the middle of their ranges")
    return msgs
