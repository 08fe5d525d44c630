"""What more than one command group uses: the usage error, output paths, one simulated run."""

from __future__ import annotations

from pathlib import Path

from aanexo.errors import AanexoError
from aanexo.sim import progress_bar, simulate


class UsageError(AanexoError):
    """A mistake in what the user asked for: reported in one line, exit status 2."""


def output_path(path: str) -> Path:
    out = Path(path)
    out.parent.mkdir(parents=True, exist_ok=True)
    if out.is_dir():
        raise UsageError(f"{out}: is a directory, expected a file name")
    return out


def save_run(sc, out: Path, quiet: bool = False, no_plots: bool = False):
    """Simulate a scenario, write its results (and figures) into ``out``, say what came out."""
    r = simulate(sc, progress=None if quiet else progress_bar(sc.name))
    r.save(out)
    if not no_plots:
        r.plot(out)
    m = r.metrics
    j = r.aan_joint
    print(
        f"{sc.name}: {m['sim_time_s']:.1f} s simulated in {m['wall_time_s']:.2f} s; "
        f"e{j + 1} in [{m['error_min'][j]:.3g}, {m['error_max'][j]:.3g}] rad, "
        f"tau{j + 1} in [{m['torque_min'][j]:.3g}, {m['torque_max'][j]:.3g}] N·m, "
        f"lambda mean {m['lambda_mean']:.2f}; wrote {out}/"
    )
    return r
