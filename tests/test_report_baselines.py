"""The section of ``aanexo reproduce`` that puts the paper's law beside the field's baselines on
the subjects (issue 24, item 4): every built-in law of the engine's table on the same plant and
sEMG, its table, its figure and its numbers in ``metrics.json``. Short runs here (11 s: past
the 10 s calibration, so the sEMG laws see the subject); ``test_sim.py``'s reproduce test runs
the whole section."""

from __future__ import annotations

import dataclasses
import json
import re

import numpy as np
import pytest

from aanexo import laws, sim
from aanexo.report import experiments, figures, markdown
from aanexo.scenario import Scenario

SUBJECTS = ("paper-aan-s1", "paper-aan-s4")
SECONDS = 11.0


@pytest.fixture(scope="module")
def section():
    return experiments.baselines_check({}, names=SUBJECTS, duration=SECONDS, progress=False)


def test_every_law_of_the_engine_s_table_runs_on_every_subject(section):
    assert list(section.runs) == list(SUBJECTS)
    for by_law in section.runs.values():
        assert list(by_law) == list(laws.BUILT_IN)
    assert section.shortened and section.duration_s == pytest.approx(SECONDS, abs=2e-3)
    assert section.calibration_s == 10.0
    # Only the sEMG laws differ from subject to subject: the plant and disturbance are the same.
    reads = {law for law in laws.BUILT_IN if section.reads_the_semg(law)}
    assert reads == {"aan-fuzzy-smc", "emg-proportional"}
    # A row's numbers are its run's: one law simulated again on its own.
    r = sim.simulate(
        Scenario.load("paper-aan-s4").with_overrides(
            {"controller.law": "pehlivan-2016", "scenario.duration": SECONDS}
        )
    )
    row = section.runs["paper-aan-s4"]["pehlivan-2016"]
    assert row.metrics["error_rms"] == r.metrics["error_rms"]
    assert row.peak_torque == float(np.abs(r.tau).max()) and row.peak_torque <= 9.0
    assert row.max_error == float(np.abs(r.e).max())
    assert row.impulse == pytest.approx(np.abs(r.tau).sum() * 1e-3, rel=1e-12)
    assert row.within_limits_fraction == 1.0
    # emg-proportional has no position feedback once the effort is trusted, and no person does
    # the task: the elbow leaves its range (nothing in a simulation stops it).
    assert section.runs["paper-aan-s1"]["emg-proportional"].within_limits_fraction < 1.0


def test_a_law_whose_runs_differ_is_one_that_reads_the_semg(section):
    s1, s4 = (section.runs[x]["smc"] for x in SUBJECTS)
    assert not section.reads_the_semg("smc")
    moved = dataclasses.replace(s4, e4=s4.e4 + 1e-12)
    other = dataclasses.replace(section, runs={**section.runs})
    other.runs["paper-aan-s4"] = {**section.runs["paper-aan-s4"], "smc": moved}
    assert other.reads_the_semg("smc") and np.array_equal(s1.e4, s4.e4)


def test_the_section_s_table_figure_and_metrics(section, tmp_path):
    fig = figures.baselines_figure(section, tmp_path / "figures")
    assert fig == "figures/baselines.png" and (tmp_path / fig).stat().st_size > 10_000
    text = "\n".join(markdown.baseline_lines(section, fig))
    assert text.startswith("## The paper's law beside the field's baselines")
    assert (
        f"cut to {SECONDS:g} s each" in text
        and f"![The paper's law beside the baselines]({fig})" in text
    )
    rows = [line for line in text.splitlines() if line.startswith("| `")]
    # Two subjects for the two sEMG laws, one row for each of the others.
    assert len(rows) == 2 * 2 + (len(laws.BUILT_IN) - 2)
    assert sum("all (the same run)" in row for row in rows) == len(laws.BUILT_IN) - 2
    emg = next(row for row in rows if row.startswith("| `emg-proportional` | 1 |"))
    r = section.runs["paper-aan-s1"]["emg-proportional"]
    assert f"| {r.metrics['error_rms'][3]:.3g} | {r.max_error:.3g} | {r.peak_torque:.2f} |" in emg
    assert "`emg-proportional` leaves the joint range on 2 of 2 subjects" in text
    ranked = re.search(r"lowest first: (.*) rad; the paper's `aan-fuzzy-smc` is (\d)", text)
    order = re.findall(r"`([a-z0-9-]+)` ", ranked.group(1))
    assert "emg-proportional" not in order and len(order) == len(laws.BUILT_IN) - 1
    first = section.runs["paper-aan-s1"]
    rms = [first[law].metrics["error_rms"][3] for law in order]
    assert rms == sorted(rms) and order.index("aan-fuzzy-smc") + 1 == int(ranked.group(2))
    exp = experiments.Experiments(paper={}, baselines=section)
    m = json.loads(json.dumps(exp.metrics()))
    assert set(m["baselines"]) == set(SUBJECTS)
    row = m["baselines"]["paper-aan-s4"]["banala-2009"]
    assert row["peak_torque"] == section.runs["paper-aan-s4"]["banala-2009"].peak_torque
    assert {"error_rms", "exo_positive_work", "exo_impulse", "within_limits_fraction"} <= set(row)
