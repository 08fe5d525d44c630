"""Virtual patients ([person]) and the bench (the aan-bench study): the person does part of
the work, their muscles give the sEMG the laws see, and the bench ranks the laws."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from aanexo import sim
from aanexo.scenario import Scenario, ScenarioError
from aanexo.study import report, run_study
from aanexo.study.spec import StudyError, load, parse

ELBOW = 3


def run(law: str = "pd-gravity", **person) -> sim.Result:
    sets = {"controller.law": law, "scenario.duration": 15.2}
    sets.update({f"person.{k}": v for k, v in person.items()})
    return sim.simulate(Scenario.load("aan-bench").with_overrides(sets))


def test_the_robot_does_less_as_the_person_can_do_more_and_everything_for_a_passive_one():
    shares = [run(capability=c).metrics["exo_work_share"][ELBOW] for c in (0.25, 0.5, 1.0)]
    assert shares[0] > shares[1] > shares[2], shares
    passive = run(kind="passive")
    assert passive.metrics["exo_work_share"][ELBOW] == 1.0
    assert not passive.tau_human.any()
    # A person at capability 0.25 gives at most a quarter of their 6 N·m.
    weak = run(capability=0.25)
    assert np.abs(weak.tau_human[:, ELBOW]).max() <= 0.25 * 6.0 + 1e-9
    assert weak.metrics["human_torque_rms"][ELBOW] > 0.5


def test_the_person_s_muscles_give_the_semg_the_paper_s_law_sees():
    weak, strong = run("aan-fuzzy-smc", capability=0.25), run("aan-fuzzy-smc", capability=1.0)
    # Recorded at 2 kHz as the loop ran (the biceps: the first channel).
    assert abs(len(weak.emg_raw) / 2000.0 - 15.2) < 0.01
    # A weak person works near their maximum: more effort (relative to their own maximum).
    ok = np.isfinite(weak.alphas[:, 1]) & np.isfinite(strong.alphas[:, 1])
    assert weak.alphas[ok, 1].mean() > strong.alphas[ok, 1].mean() + 0.05
    # A passive person's sEMG is the noise floor alone: far below a working person's.
    passive = run("aan-fuzzy-smc", kind="passive")
    assert passive.emg_raw.std() < 0.2 * weak.emg_raw.std()


def test_a_slacking_person_does_less_over_the_trials_while_the_robot_holds_the_error_small():
    r = run("smc", kind="slacking", capability=1.0)
    trial = 7.6
    per = [
        np.sqrt(np.mean(r.tau_human[(r.t >= k * trial) & (r.t < (k + 1) * trial), ELBOW] ** 2))
        for k in range(2)
    ]
    assert per[1] < 0.9 * per[0], per


def test_a_fatiguing_person_gives_less_as_the_session_goes_on():
    r = run(capability=0.25, fatigue_rate=0.2, recovery_rate=0.0)
    first, last = r.tau_human[r.t < 3.0, ELBOW], r.tau_human[r.t > 12.0, ELBOW]
    assert np.abs(last).max() < 0.8 * np.abs(first).max()


def test_bad_person_settings_are_one_line_naming_the_key():
    with pytest.raises(ScenarioError, match="person.capability"):
        run(capability=1.5)
    with pytest.raises(ScenarioError, match=r"person\.kp: expected 4"):
        run(kp=[1.0, 2.0])
    text = Scenario.load("aan-bench").raw
    assert text["emg"]["source"] == "person"
    with pytest.raises(ScenarioError, match=r'emg.source = "person" needs a \[person\]'):
        Scenario.from_text('[scenario]\nname = "x"\n[emg]\nsource = "person"\n')


BENCH = """
[study]
scenario = "aan-bench"
runs = 1
set = { "scenario.duration" = 7.6 }

[[grid]]
key = "controller.law"
values = ["pd-gravity", "banala-2009"]

[[grid]]
key = "person"
values = [
    { label = "passive", "person.kind" = "passive" },
    { label = "weak", "person.capability" = 0.25 },
    { label = "strong", "person.capability" = 1.0 },
]

[bench]
"""


def test_the_bench_ranks_the_laws_by_how_they_step_back(tmp_path):
    s = parse(BENCH, str(tmp_path / "bench.toml"), tmp_path)
    assert s.n_runs == 6
    assert s.parameters(1) == {"controller.law": "pd-gravity", "person": "weak"}
    assert s.overrides(1)["person.capability"] == 0.25
    run_study(s, tmp_path / "out", workers=1)
    path = report(tmp_path / "out")
    text = path.read_text()
    assert "## The bench: which law assists as needed" in text
    assert (tmp_path / "out" / "figures" / "bench_share_all.png").exists()
    import json

    bench = json.loads((tmp_path / "out" / "summary.json").read_text())["bench"]
    laws = bench["tasks"]["all"]["laws"]
    for law in ("pd-gravity", "banala-2009"):
        r = laws[law]
        weak, strong = r["persons"]["weak"]["share"], r["persons"]["strong"]["share"]
        assert strong < weak and r["slope"] < 0 and r["ratio"] == pytest.approx(strong / weak)
    assert set(bench["tasks"]["all"]["ranking"]) == {"pd-gravity", "banala-2009"}


def test_the_bundled_bench_covers_every_built_in_law_and_person():
    from aanexo.laws import BUILT_IN

    s = load("aan-bench")
    laws = next(a for a in s.grid if a.key == "controller.law").values
    assert set(laws) == set(BUILT_IN)
    persons = next(a for a in s.grid if a.key == "person").values
    assert persons[0] == "passive" and {"slacking", "fatiguing"} <= set(persons)


def test_bench_and_table_axes_are_checked():
    with pytest.raises(StudyError, match="bench.law: 'controller.theta'"):
        parse(BENCH + 'law = "controller.theta"\n')
    bad = BENCH.replace('{ label = "passive", "person.kind" = "passive" },', "0.5,")
    with pytest.raises(StudyError, match="all tables or none"):
        parse(bad)


# --- the person on the simulated motors -------------------------------------------------------

MOTORS = {
    "controller.law": "pd-gravity",
    "controller.rate_hz": 250.0,
    "controller.kd": [4, 4, 4, 2],
}


def on_the_motors(duration: float = 7.6, **person):
    """The bench's base scenario through the runtime's tick on the simulated motors (lock-step,
    the rig paper-x8 at 250 Hz), one trial: the log's columns and the prepared runtime."""
    from aanexo.runtime.lockstep import lockstep
    from aanexo.runtime.prepare import prepare
    from aanexo.runtime.rig import Rig

    # One trial, the session as long: at the stop the target is at rest, and stays there.
    sets = {**MOTORS, "trajectory.repeats": 1, "scenario.duration": duration}
    sets.update({f"person.{k}": v for k, v in person.items()})
    p = prepare(
        Scenario.load("aan-bench").with_overrides(sets), Rig.load("paper-x8"), duration=duration
    )
    return lockstep(p), p


def test_on_the_simulated_motors_the_person_does_their_part_and_their_muscles_give_the_semg():
    from aanexo.runtime.exits import STATES

    (weak, pw), (strong, ps) = on_the_motors(capability=0.25), on_the_motors(capability=1.0)
    for log, p in ((weak, pw), (strong, ps)):
        assert p.runtime.cause[2] == 1 and log["state"][-1] == STATES["off"]
    run = [log["state"] <= STATES["run"] for log in (weak, strong)]
    # The observer reads what the controller's model does not explain: the person's torque and
    # their arm's weight. A strong person carries their arm (nearly nothing left); a weak one
    # leaves most of it to the robot.
    ext = [
        np.sqrt(np.mean(log["tau_ext4"][r] ** 2))
        for log, r in zip((weak, strong), run, strict=True)
    ]
    assert ext[1] < 0.4 and ext[0] > ext[1] + 0.5, ext
    # The robot does more for the weak one.
    tau = [
        np.sqrt(np.mean(log["tau4"][r] ** 2)) for log, r in zip((weak, strong), run, strict=True)
    ]
    assert tau[0] > tau[1] + 0.3, tau
    # The laws see the person's muscles: the weak person works nearer their maximum.
    alpha = [
        np.nanmean(log["alpha_j4"][r & (log["t"] > 5.0)])
        for log, r in zip((weak, strong), run, strict=True)
    ]
    assert alpha[0] > alpha[1] + 0.05, alpha


def test_a_session_with_a_simulated_person_runs_in_real_time_and_needs_simulated_motors(
    tmp_path, capsys
):
    from aanexo.cli import main
    from aanexo.runtime.log import read_log

    path = tmp_path / "person.mcap"
    args = ["run", "aan-bench", "--rig", "paper-x8", "--yes", "--no-rt", "--duration", "2"]
    args += [f"--set={k}={v}" for k, v in MOTORS.items()] + ["--set", "person.capability=0.5"]
    args += ["--rig-set", "safety.watchdog_ms=100", "--rig-set", "safety.comm_loss_ms=200"]
    assert main(args + ["--motors", "sim", "--log", str(path)]) == 0, capsys.readouterr().err
    log = read_log(path)
    assert log["complete"]
    rows = log["topics"]["/tick"]
    assert max(abs(r["tau_ext4"]) for r in rows) > 0.5  # the person's torque, observed
    capsys.readouterr()
    assert main(args + ["--motors", "can"]) == 2
    err = capsys.readouterr().err
    errors = [line for line in err.splitlines() if line.startswith("aanexo: error:")]
    assert len(errors) == 1 and errors[0].endswith(
        "[person]: a simulated person needs --motors sim"
    )


def per_trial(law: str, kind: str, trials: int = 6) -> tuple[list[float], list[float]]:
    """The elbow's error RMS and the law's learnt torque RMS, per trial of the bench's movement
    (7.6 s), with a person of ``kind`` (tracking: capability 1)."""
    sets = {
        "controller.law": law,
        "person.kind": kind,
        "person.capability": 1.0,
        "trajectory.repeats": trials,
        "scenario.duration": 7.6 * trials,
    }
    r = sim.simulate(Scenario.load("aan-bench").with_overrides(sets))
    err, learnt = [], []
    for k in range(trials):
        m = (r.t >= 7.6 * k) & (r.t < 7.6 * (k + 1))
        err.append(float(np.sqrt(np.mean((r.q[m, ELBOW] - r.q_d[m, ELBOW]) ** 2))))
        if "learnt" in r.signals:
            learnt.append(float(np.sqrt(np.mean(r.signals["learnt"][m] ** 2))))
    return err, learnt


@pytest.mark.parametrize("law", ["emken-2007", "wolbrecht-2008"])
def test_the_learning_laws_learn_the_passive_person_and_leave_the_capable_one_alone(law):
    # A passive person: the error falls over the repeats (the law learns the arm's weight).
    err, learnt = per_trial(law, "passive")
    assert err[-1] < 0.6 * err[0], err
    # A capable person who tracks: the law learns little of what it learns for a passive one.
    _, learnt_capable = per_trial(law, "tracking")
    assert max(learnt_capable) < 0.15 * learnt[-1], (learnt_capable, learnt)


def test_without_adaptation_the_passive_person_s_error_does_not_fall():
    err, _ = per_trial("pd-gravity", "passive")
    assert abs(err[-1] - err[0]) < 0.05 * err[0], err


def test_a_law_written_in_python_joins_the_bench_with_one_value(tmp_path):
    import json
    import shutil

    shutil.copy(Path(__file__).resolve().parents[1] / "examples/impedance_law.py", tmp_path)
    text = BENCH.replace(
        'values = ["pd-gravity", "banala-2009"]',
        'values = ["pd-gravity", "python:impedance_law.py:Impedance"]',
    )
    s = parse(text, str(tmp_path / "bench.toml"), tmp_path)
    run_study(s, tmp_path / "out", workers=1)
    report(tmp_path / "out")
    bench = json.loads((tmp_path / "out" / "summary.json").read_text())["bench"]
    laws = bench["tasks"]["all"]["laws"]
    ours = laws["python:impedance_law.py:Impedance"]
    assert ours["persons"]["weak"]["runs"] == 1 and np.isfinite(ours["slope"])
    assert "python:impedance_law.py:Impedance" in (tmp_path / "out" / "report.md").read_text()
