"""``aanexo session report``: its first-day rough edges (issue 25).

A session log written as ``aanexo run --log`` writes it (the runtime's log writer, the session's
own metadata) from the runtime on the simulated motors in lock-step: the paper's sliding mode
for 3 s, then the controlled stop that every session ends with (3.5 s). Like the user's session,
its first tick overran and swallowed two deadlines, and three ticks overran in all."""

from __future__ import annotations

import json

import matplotlib.pyplot as plt
import numpy as np
import pytest

import aanexo
from aanexo import plots
from aanexo.cli import main
from aanexo.runtime.lockstep import lockstep
from aanexo.runtime.log import SessionLog
from aanexo.runtime.prepare import prepare
from aanexo.runtime.review import STOPPING, load, timing
from aanexo.runtime.rig import Rig
from aanexo.runtime.session import Session

RATE = 250.0
SWALLOWED = 2  # the deadlines the first tick's overrun swallowed
OVERRUNS = (0, 400, 900)  # ticks (rows) that overran


def write_log(path, scenario: str = "paper-smc", **over):
    rig = Rig.load("paper-x8")
    sc = aanexo.Scenario.load(scenario).with_overrides(
        {"controller.theta": 2.0, "scenario.duration": 3.0, **over}
    )
    prep = prepare(sc, rig)
    s = Session(prep, motors="sim", log=None, status=None)
    meta, attachments = s._meta(), s._attachments()
    ticks = lockstep(prep)
    rows = np.column_stack([ticks[k] for k in prep.names])
    rows = np.delete(rows, np.arange(1, 1 + SWALLOWED), axis=0)
    log = SessionLog(path, prep.names, meta, attachments)
    for k, row in enumerate(rows):
        log.tick(row, (4000.0, 30.0, 400.0, int(k in OVERRUNS)))
    log.close()
    assert log.error is None
    return path, ticks


@pytest.fixture(scope="module")
def drawn(tmp_path_factory):
    """The report of that log, and every figure it drew (their axes, before they closed)."""
    d = tmp_path_factory.mktemp("report")
    path, ticks = write_log(d / "s.mcap")
    figures = {}
    save = plots.save_figure

    def keep(fig, p, *a, **k):
        figures[p.name] = [
            {
                "title": ax.get_title(),
                "ylabel": ax.get_ylabel(),
                "xlim": ax.get_xlim(),
                "lines": [(ln.get_label(), ln.get_xdata(), ln.get_ydata()) for ln in ax.lines],
            }
            for ax in fig.axes
        ]
        return save(fig, p, *a, **k)

    mp = pytest.MonkeyPatch()
    mp.setattr(plots, "save_figure", keep)
    try:
        assert main(["session", "report", str(path), "--out", str(d / "rep")]) == 0
    finally:
        mp.undo()
        plt.close("all")
    return {"path": path, "ticks": ticks, "rep": d / "rep", "figures": figures}


def test_every_figure_covers_the_whole_session_and_marks_the_stop(drawn):
    rec = load(drawn["path"])
    t = rec.ticks["t"]
    stop = t[np.argmax(rec.ticks["state"] >= STOPPING)]
    assert 2.9 < stop < 3.1 and t[-1] > stop + 3  # the stop is in the log
    figs = drawn["figures"]
    assert {"paper-smc_errors.png", "paper-smc_torques.png", "tau_ext.png"} <= set(figs)
    for name, axes in figs.items():
        if name == "timing.png":  # histograms, not over time
            continue
        for ax in axes:
            assert ax["xlim"][0] <= 0.0 and ax["xlim"][1] >= t[-1], (name, ax["ylabel"])
            marks = [x for label, x, _ in ax["lines"] if label == "stop began"]
            assert len(marks) == 1 and np.allclose(marks[0], stop), (name, ax["ylabel"])
    text = (drawn["rep"] / "report.md").read_text()
    assert f"the stop began at {stop:.2f} s" in text


def test_the_report_draws_the_observers_torque_per_joint(drawn):
    rec = load(drawn["path"])
    axes = drawn["figures"]["tau_ext.png"]
    assert len(axes) == rec.n
    for j, ax in enumerate(axes):
        (_, x, y), *_ = [ln for ln in ax["lines"] if ln[0] == "τ_ext (observer)"]
        assert np.array_equal(x, rec.ticks["t"]) and np.array_equal(y, rec.ticks[f"tau_ext{j + 1}"])
    assert "figures/tau_ext.png" in (drawn["rep"] / "report.md").read_text()


def test_the_figure_and_the_text_count_the_same_missed_deadlines(drawn):
    rec = load(drawn["path"])
    assert rec.ticks["miss"].sum() == len(OVERRUNS)
    misses = timing(rec)["misses"]
    assert misses == len(OVERRUNS) + SWALLOWED
    (title, *_) = [ax["title"] for ax in drawn["figures"]["timing.png"] if "missed" in ax["title"]]
    assert f"{misses} missed deadlines" in title
    text = (drawn["rep"] / "report.md").read_text()
    assert f"{misses} missed deadlines" in text
    m = json.loads((drawn["rep"] / "metrics.json").read_text())["session"]
    assert m["timing"]["misses"] == misses


def test_the_metrics_give_the_sessions_real_durations(drawn):
    rec = load(drawn["path"])
    t, state = rec.ticks["t"], rec.ticks["state"]
    m = json.loads((drawn["rep"] / "metrics.json").read_text())["session"]
    # The tracking (lead-in and run) lasted 3 s, the session 6.5 s and one tick: what its summary
    # says (the schedule's time after its last tick), whatever the ticks an overrun swallowed.
    assert m["metrics"]["sim_time_s"] == pytest.approx(t[state < STOPPING][-1] + 1 / RATE)
    assert m["metrics"]["sim_time_s"] == pytest.approx(3.0)
    assert m["duration_s"] == pytest.approx(t[-1] + 1 / RATE) == m["metrics"]["wall_time_s"]
    assert m["duration_s"] == pytest.approx(6.504)


def test_no_semg_panel_in_a_session_without_semg(drawn):
    assert load(drawn["path"]).meta["emg"] == "none"
    for name, axes in drawn["figures"].items():
        for ax in axes:
            assert "sEMG" not in ax["title"] + ax["ylabel"], name
            assert "effort" not in ax["ylabel"], name
    assert "state.png" in drawn["figures"] and "quality_and_state.png" not in drawn["figures"]


def test_the_report_names_the_controllers_model_and_the_plant(drawn):
    meta = load(drawn["path"]).meta
    assert meta["model"] == "paper ('paper', 4 joints)"
    assert meta["plant"] == "paper ('paper', 4 joints), masses and inertias / (1 + 0.2)"
    text = (drawn["rep"] / "report.md").read_text()
    assert "controller's model: paper ('paper', 4 joints)" in text
    assert "plant (the simulated motors'): paper ('paper', 4 joints), masses and" in text


def test_a_session_on_real_motors_names_no_simulated_plant():
    sc = aanexo.Scenario.load("paper-smc").with_overrides({"controller.theta": 2.0})
    s = Session(prepare(sc, Rig.load("paper-x8")), motors="can", log=None, status=None)
    meta = s._meta()
    assert meta["model"] == "paper ('paper', 4 joints)" and "plant" not in meta


def test_the_aan_figure_has_no_effort_panel_without_semg():
    from aanexo.runtime.review import tracking_result

    sc = aanexo.Scenario.load("paper-aan-s2").with_overrides(
        {"controller.theta": 2.0, "scenario.duration": 2.0}
    )
    r = tracking_result(sc, lockstep(prepare(sc, Rig.load("paper-x8"))), whole=True)
    assert [ax.get_ylabel() for ax in plots.plot_aan(r).axes][2] == "effort α (%)"
    r.alpha[:] = np.nan  # a session without sEMG: no effort
    labels = [ax.get_ylabel() for ax in plots.plot_aan(r).axes]
    plt.close("all")
    assert labels == ["e4 (rad)", "τ4 (N·m)", "λ"]
    assert r.marks == {"stop began": pytest.approx(2.0)}
