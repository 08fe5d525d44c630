"""The paper's fuzzy system evaluated on a grid by scikit-fuzzy and by aanexo, in one process.

scikit-fuzzy runs its control API (``ControlSystemSimulation``, one ``compute()`` per point, the
way its users write it) with the same 101-point output universe as MATLAB; aanexo evaluates the
grid as one array. The results are compared too (they differ where the input universes of
scikit-fuzzy discretise the inputs and where its centroid integrates piecewise-linearly).

    python benchmarks/fuzzy_vs_skfuzzy.py [--points 40]
"""

from __future__ import annotations

import argparse
import sys
import time
import warnings
from pathlib import Path

import numpy as np
import skfuzzy as fuzz

import aanexo

# The scikit-fuzzy form of the paper's system lives with the tests' references.
sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "tests"))
from fuzzy_reference import skfuzzy_paper  # noqa: E402


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--points", type=int, default=40, help="grid points per input (default 40)")
    args = ap.parse_args()
    warnings.filterwarnings("ignore", category=DeprecationWarning)
    e = np.linspace(-0.1, 0.1, args.points)
    a = np.linspace(0, 100, args.points)
    grid = np.array([(x, y) for x in e for y in a])

    sim = skfuzzy_paper(20001, 1001, 101)
    t0 = time.perf_counter()
    ref = np.empty(len(grid))
    for k, (x, y) in enumerate(grid):
        sim.input["error"] = x
        sim.input["effort"] = y
        sim.compute()
        ref[k] = sim.output["lambda"]
    t_sk = (time.perf_counter() - t0) / len(grid)

    fis = aanexo.FuzzySystem.paper()
    big = np.tile(grid, (max(1, 2_000_000 // len(grid)), 1))
    fis.evaluate(big[:1000])
    t0 = time.perf_counter()
    ours_big = fis.evaluate(big)
    t_ours = (time.perf_counter() - t0) / len(big)
    ours = ours_big[: len(grid), 0]

    print(
        f"aanexo {aanexo.__version__} vs scikit-fuzzy {fuzz.__version__}: paper system,"
        f" {len(grid)}-point grid"
    )
    print(f"scikit-fuzzy: {t_sk * 1e6:10.1f} µs per evaluation")
    print(
        f"aanexo:       {t_ours * 1e6:10.4f} µs per evaluation"
        f" ({1 / t_ours / 1e6:.2f} million per second, vectorised, {len(big)} rows)"
    )
    print(f"ratio scikit-fuzzy / aanexo: {t_sk / t_ours:,.0f}")
    print(
        f"max |difference| at 101 output points: {np.abs(ours - ref).max():.3g}"
        " (scikit-fuzzy integrates the sampled set piecewise-linearly; MATLAB sums it)"
    )


if __name__ == "__main__":
    main()
