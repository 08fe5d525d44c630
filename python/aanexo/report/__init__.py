"""``aanexo reproduce``: every experiment of the paper's Section 5, its figures, and a report that
puts each number the paper gives beside ours.

- :mod:`~aanexo.report.experiments` runs the simulations and returns data, no markdown;
- :mod:`~aanexo.report.figures` draws the figures from that data;
- :mod:`~aanexo.report.markdown` writes ``report.md`` from that data and the figures' paths;
- :func:`reproduce` runs the three in turn and writes ``metrics.json`` and ``report.md``.
"""

from __future__ import annotations

import json
import time
from pathlib import Path

from aanexo.report import experiments, figures, markdown
from aanexo.report.experiments import ROBUSTNESS_RUNS

__all__ = ["ROBUSTNESS_RUNS", "experiments", "figures", "markdown", "reproduce"]


def reproduce(
    out: str | Path = "results", progress: bool = True, robustness_runs: int = ROBUSTNESS_RUNS
) -> Path:
    """Run every paper scenario and write ``report.md``, ``metrics.json`` and ``figures/``;
    with ``robustness_runs`` > 0, the robustness study in ``robustness/`` as well."""
    t0 = time.perf_counter()
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    exp = experiments.run(out, progress, robustness_runs)
    figs = figures.draw(exp, out / "figures")
    (out / "metrics.json").write_text(json.dumps(exp.metrics(), indent=2))
    wall = time.perf_counter() - t0
    (out / "report.md").write_text(markdown.report(exp, figs, wall))
    return out / "report.md"
