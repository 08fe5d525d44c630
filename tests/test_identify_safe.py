"""Identification that cannot weaken the controlled stop, and its first-day rough edges.

The user's case (issue 22): a session that moved only the elbow — the paper's sliding mode on
the paper's trajectory (0 → 120° → 0 at the elbow), through the runtime on the simulated RMD-X8
motors, its plant the paper's arm scaled by 1/(1 + ρ) and a 0.5 N·m disturbance on the elbow —
logged to ``.mcap`` by the runtime's own writer. Identified from it, the fit used to move the
shoulder's parameters freely (nothing in the data sees them) and predicted joint 2's torque, RMS
0.006 N·m, with an error of 1.37 N·m on its own data. Now the base parameters the data do not
determine keep the prior's values, and a fit worse than the prior is refused.
"""

from __future__ import annotations

import json
import re
import shutil

import numpy as np
import pytest

import aanexo
from aanexo.cli import main
from aanexo.identify import IdentifyError, identify, load
from aanexo.identify import fit as fitmod
from aanexo.identify import identification as idmod
from aanexo.runtime.lockstep import lockstep
from aanexo.runtime.log import SessionLog
from aanexo.runtime.prepare import prepare
from aanexo.runtime.rig import Rig
from aanexo.scenario import to_toml


def session_log(path, overrides: dict, duration: float = 40.0):
    """``paper-smc`` with ``overrides`` through the runtime on simulated motors (lock-step), its
    ticks written to ``path`` by the runtime's log writer, as ``aanexo run --log`` writes them."""
    rig = Rig.load("paper-x8")
    sc = aanexo.Scenario.load("paper-smc").with_overrides(
        {"controller.theta": 2.0, "scenario.duration": duration, **overrides}
    )
    prep = prepare(sc, rig)
    ticks = lockstep(prep)
    log = SessionLog(path, prep.names, {}, {"scenario.toml": to_toml(sc.raw), "rig.toml": rig.text})
    rows = np.column_stack([ticks[k] for k in prep.names])
    for row in rows:
        log.tick(row, (0.0, 0.0, 0.0, 0))
    log.close()
    assert log.error is None
    return path


@pytest.fixture(scope="module")
def logs(tmp_path_factory):
    d = tmp_path_factory.mktemp("logs")
    elbow = session_log(d / "elbow.mcap", {})
    # Still: the elbow creeps at 0.01 rad/s (below the minimum speed), no disturbance.
    still = session_log(
        d / "still.mcap",
        {"trajectory.v_max": 0.01, "disturbance.0.amplitude": 0.0},
        duration=20.0,
    )
    return {"elbow": elbow, "still": still, "dir": d}


@pytest.fixture(scope="module")
def elbow_id(logs, tmp_path_factory):
    out = tmp_path_factory.mktemp("id") / "elbow"
    assert main(["identify", str(logs["elbow"]), "--model", "paper", "--out", str(out), "-q"]) == 0
    return out, json.loads((out / "identification.json").read_text())


def test_the_session_moved_only_the_elbow(elbow_id):
    _, table = elbow_id
    motion = table["joint_motion"]
    assert motion["moved_enough"] == [False, False, False, True]
    assert max(motion["range_deg"][:3]) < 2.0 and motion["range_deg"][3] > 100.0
    assert table["samples_used_per_joint"][:3] == [0, 0, 0]


def test_undetermined_base_parameters_keep_the_prior(elbow_id):
    """Every base parameter of the shoulder (joints 1-3: their friction, their inertia, the
    upper arm's moments) keeps the prior's value, and the report names each and says why."""
    out, table = elbow_id
    rows = {b["name"]: b for b in table["base_parameters"]}
    held = {h["name"]: h["because"] for h in table["undetermined"]}
    assert {"Izz1 + Iyy2 + Ia1", "mx2", "mx3 − 0.413·m4", "fv1", "fc1", "fv3", "Ia3"} <= set(held)
    assert "joint 1 (shoulder_1), which did not move" in held["fv1"]
    assert "joints 2, 3 (shoulder_2, shoulder_3), which did not move" in held["mx3 − 0.413·m4"]
    # The elbow's own first moments and friction are what the data determine.
    assert rows["mx4"]["determined"] and rows["fc4"]["determined"]
    assert table["rank"]["data"] == sum(b["determined"] for b in rows.values()) < 32 // 2
    for name in held:
        b = rows[name]
        assert not b["determined"] and b["std"] is None
        # The physical prior's value, to 1e-6 of the parameter's size (Table 2 made physical:
        # its forearm breaks the triangle inequality by 0.0019 kg·m², about 1 % of a size).
        assert abs(b["identified"] - b["prior_physical"]) <= 1e-6 * b["scale"]
        assert abs(b["prior_physical"] - b["prior"]) <= 2e-2 * b["scale"]
    report = (out / "report.md").read_text()
    assert "## Base parameters the data do not determine" in report
    assert "| `fv1` | only in the torque of joint 1 (shoulder_1), which did not move" in report


def test_the_fit_is_not_worse_than_the_prior_on_its_own_data(elbow_id):
    """Joint by joint, within the refusal's tolerance; the shoulder's error is the prior's (it
    used to be 1.37 N·m on joint 2); the shoulder that holds the forearm gains from the elbow's
    data; the model passes `model check` and its stop law is the prior's (no absurd inertia)."""
    out, table = elbow_id
    fit = table["residual_rms"]["fit"]
    ours, prior = np.array(fit["identified"]), np.array(fit["prior"])
    limit = aanexo.Model.paper().effort_limits
    assert np.all(ours <= prior * (1 + idmod.WORSE_TOLERANCE) + idmod.WORSE_TOLERANCE_OF_LIMIT
                  * limit), (ours, prior)  # fmt: skip
    assert np.all(np.abs(ours[:2] - prior[:2]) < 2e-3) and ours[:2].max() < 0.03, ours
    assert ours[2] < 0.5 * prior[2]  # the forearm's weight, seen at the shoulder
    assert ours[3] < prior[3]
    model = aanexo.load_model(out / "model.toml")
    paper = aanexo.Model.paper()
    for q in ([0, 0, 0, 0], [0.3, -0.2, 0.5, 1.0], [1.0, 0.4, -0.6, 2.0]):
        # The shoulder's inertia is the prior's where the data did not see it.
        np.testing.assert_allclose(
            model.mass_matrix(q)[:2, :2], paper.mass_matrix(q)[:2, :2], rtol=0.05, atol=2e-3
        )
    assert main(["model", "check", str(out / "model.toml")]) == 0
    # The runtime takes it with the rig's own stop law, as it takes the prior (the free fit's
    # model was refused: "the stop would drop the limb", asking for a stiffer hold_kd).
    sc = aanexo.Scenario.load("paper-smc").with_overrides(
        {"controller.theta": 2.0, "model.controller": str(out / "model.toml")}
    )
    prepare(sc, Rig.load("paper-x8"))


def test_a_fit_worse_than_the_prior_is_refused(logs, tmp_path, capsys, monkeypatch):
    """The fit as it was (every base parameter free, however little the data see it): its
    shoulder predictions are far worse than the prior's on its own data. Refused: exit 2, one
    line naming the joints, both RMS values and what to excite; nothing written."""
    monkeypatch.setattr(
        fitmod, "undetermined", lambda a, scale, max_std=1.0: (
            np.zeros(a.shape[1], dtype=bool), np.zeros(a.shape[1]))
    )  # fmt: skip
    out = tmp_path / "id"
    argv = ["identify", str(logs["elbow"]), "--model", "paper", "--out", str(out), "-q"]
    assert main(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1, err
    line = err[0]
    assert line.startswith("aanexo: error: refused: the identified model predicts its own "
                           "fitting data worse than the prior")  # fmt: skip
    ours, prior = re.search(
        r"joint 2 \(shoulder_2\) ([\d.]+) N·m against the prior's ([\d.]+) N·m", line
    ).groups()
    assert float(ours) > 0.5 and float(ours) > 20 * float(prior), line  # the user's 1.37 N·m
    assert f"nothing written to {out}" in line
    assert "move joints 1, 2, 3 (shoulder_1, shoulder_2, shoulder_3) through at least 20°" in line
    assert "`aanexo excite paper --out excite.toml`" in line
    assert not out.exists()
    # From Python: the refused fit comes with the exception, for a look at it.
    (rec,) = load(logs["elbow"])
    with pytest.raises(idmod.WorseThanPrior) as e:
        identify([rec], aanexo.Model.paper())
    assert 1 in e.value.joints and e.value.identified[1] > 10 * e.value.prior[1]
    assert e.value.identification.model is not None


def _run_on(plant, prior, seconds, tmp_path):
    from test_identify import EXCITE, run

    data = run(plant, prior, EXCITE, seconds, seed=5)
    np.savez(tmp_path / "right.npz", **data)
    return tmp_path / "right.npz"


def test_noise_does_not_refuse_a_good_fit(tmp_path):
    """A prior that is the truth (the example arm, friction and all): the identified model can
    only match it, within the quantisation and the noise; it is not refused, and the tolerance
    is what keeps it so on some joint."""
    from aanexo.identify.example import example_arm

    arm = example_arm()
    path = _run_on(arm, arm, 30.0, tmp_path)
    ident = identify(load(path), arm)
    ours, prior = ident.rms_errors(ident.samples)
    assert np.any(ours > prior)  # a strict "never worse" would have refused it
    assert np.all(ours <= prior * 1.05 + 0.002 * arm.effort_limits)
    np.testing.assert_allclose(ours, prior, rtol=0.05)


def test_a_log_without_motion_is_one_line(logs, tmp_path, capsys):
    argv = ["identify", str(logs["still"]), "--model", "paper", "--out", str(tmp_path / "o")]
    assert main(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert not any("Traceback" in x for x in err)
    assert err[-1].startswith("aanexo: error:") and "no motion" in err[-1], err
    assert "still.mcap" in err[-1] and "aanexo excite" in err[-1]
    assert not (tmp_path / "o").exists()
    with pytest.raises(IdentifyError, match="no motion"):
        identify(load(logs["still"]), aanexo.Model.paper())


def test_a_still_validation_log_is_reported_in_newton_metres(logs, elbow_id, tmp_path, capsys):
    """Its torque hardly moves on the joints that carry nothing: their errors in N·m, not
    1e15 % of nothing; the report and stderr say that no joint moves in it."""
    out = tmp_path / "id"
    argv = ["identify", str(logs["elbow"]), "--model", "paper", "--out", str(out), "-q"]
    assert main([*argv, "--validate", str(logs["still"]), "--no-plots"]) == 0
    said = capsys.readouterr()
    assert "no joint moves in it" in said.err
    line = said.out.strip()
    per_joint = line.split("per joint: ")[1].split("; wrote")[0].split(", ")
    assert len(per_joint) == 4
    assert per_joint[0].endswith("N·m)") and per_joint[1].endswith("N·m)")  # ~0 torque
    pcts = [float(x) for x in re.findall(r"([\d.e+]+) %", line)]
    assert all(p < 1000 for p in pcts), line
    table = json.loads((out / "identification.json").read_text())
    assert table["residual_rms"]["validate"]["moving"] == [False] * 4
    assert table["residual_rms"]["validate"]["relative"][:2] == [False, False]
    assert "no joint moves in it" in (out / "report.md").read_text()


def test_every_input_is_checked_before_any_work(logs, tmp_path, capsys, monkeypatch):
    def never(*a, **k):
        raise AssertionError("the fit ran before the inputs were checked")

    monkeypatch.setattr(idmod, "identify", never)
    base = ["identify", str(logs["elbow"]), "--model", "paper", "-q"]
    for extra, expected in (
        (["--validate", str(tmp_path / "check.mcap")], "check.mcap: no such file"),
        (["--validate", str(tmp_path)], "no NAME.npz in this folder"),
        (["--rig", str(tmp_path / "rig.toml")], "rig.toml"),
        (["--cutoff", "-1"], "cutoff"),
    ):
        assert main([*base, "--out", str(tmp_path / "o"), *extra]) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and expected in err[0], (extra, err)
    assert not (tmp_path / "o").exists()


def test_an_output_folder_is_not_overwritten_without_force(logs, elbow_id, tmp_path, capsys):
    out = tmp_path / "id"
    out.mkdir()
    (out / "model.toml").write_text("# an earlier identification\n")
    (out / "figures").mkdir()
    (out / "figures" / "fit-1-old.png").write_bytes(b"old")
    argv = ["identify", str(logs["elbow"]), "--model", "paper", "--out", str(out), "-q"]
    assert main([*argv, "--no-plots"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--force" in err[0] and "not empty" in err[0]
    assert (out / "model.toml").read_text() == "# an earlier identification\n"
    assert main([*argv, "--no-plots", "--force"]) == 0
    assert (out / "model.toml").read_text().startswith("# Identified by aanexo identify")
    assert not (out / "figures" / "fit-1-old.png").exists()  # no stale figure beside it
    (tmp_path / "empty").mkdir()  # an empty folder is fine
    assert main([*argv[:-2], str(tmp_path / "empty"), "-q", "--no-plots"]) == 0


def test_a_log_cut_short_is_identified_with_a_warning(logs, tmp_path, capsys):
    """The log's writer was killed: only its complete chunks are read (as `session report` does,
    which says "cut short"); identify says so on stderr and in the report."""
    cut = tmp_path / "cut.mcap"
    data = logs["elbow"].read_bytes()
    cut.write_bytes(data[: int(0.6 * len(data))])
    (rec,) = load(cut)
    (whole,) = load(logs["elbow"])
    assert rec.complete is False and whole.complete is True
    assert 0 < len(rec.t) < len(whole.t)
    out = tmp_path / "id"
    assert main(["identify", str(cut), "--model", "paper", "--out", str(out), "-q",
                 "--no-plots"]) == 0  # fmt: skip
    err = capsys.readouterr().err
    assert err.count("cut.mcap: the log was cut short") == 1, err  # once, on stderr
    assert "the log was cut short" in (out / "report.md").read_text()
    table = json.loads((out / "identification.json").read_text())
    assert table["complete_logs"] == {str(cut): False}
    # The same log, whole, says nothing of the kind.
    shutil.copy(logs["elbow"], tmp_path / "whole.mcap")
    assert main(["identify", str(tmp_path / "whole.mcap"), "--model", "paper", "--out",
                 str(tmp_path / "id2"), "-q", "--no-plots"]) == 0  # fmt: skip
    assert "cut short" not in capsys.readouterr().err


def test_the_figures_show_residuals_rms_names_friction_and_uncertainty(elbow_id, monkeypatch):
    """What a reader sees: per joint a torque panel and a residual panel, each naming the joint
    and giving its RMS; a friction panel per joint with the identified curve; the base
    parameters with error bars."""
    from aanexo import plots
    from aanexo.identify import output

    out, table = elbow_id
    report = (out / "report.md").read_text()
    for name in ("fit-1-elbow.png", "friction.png", "parameters.png"):
        assert (out / "figures" / name).stat().st_size > 10_000
        assert f"(figures/{name})" in report
    assert "| 4 elbow |" in report and "± " in report  # names, standard deviations
    seen = {}

    def keep(fig, path, dpi=110):
        seen[path.name] = fig
        return path

    monkeypatch.setattr(plots, "save_figure", keep)
    ident = identify(load(table["files"][0]), aanexo.Model.paper())
    output.report(ident, output.summary(ident, None, "paper"), None, out.parent / "r", True)
    torque = seen["fit-1-elbow.png"].axes
    assert len(torque) == 8
    titles = [a.get_title(loc="left") for a in torque]
    assert titles[0].startswith("joint 1 (shoulder_1): torque RMS")
    assert titles[6].startswith("joint 4 (elbow)") and titles[7].startswith("residual")
    legend = [t.get_text() for t in torque[7].get_legend().get_texts()]
    fit = table["residual_rms"]["fit"]
    assert legend == [f"prior: RMS {fit['prior'][3]:.3g}",
                      f"identified: RMS {fit['identified'][3]:.3g}"]  # fmt: skip
    friction = [a for a in seen["friction.png"].axes if a.get_visible()]
    assert len(friction) == 4 and friction[3].get_title(loc="left") == "joint 4 (elbow)"
    labels = [t.get_text() for t in friction[3].get_legend().get_texts()]
    assert any(x.startswith("identified: fv") for x in labels)
    params = seen["parameters.png"].axes[0]
    assert len(params.get_yticklabels()) == 32
    assert any(c.__class__.__name__ == "ErrorbarContainer" for c in params.containers)


def test_model_check_warns_of_an_old_identification_worse_than_the_prior(elbow_id, tmp_path,
                                                                         capsys):  # fmt: skip
    """A model identified before the refusal existed (its identification.json beside it says it
    predicts joint 2 worse than the prior): `model check` says so; the good one passes clean."""
    out, table = elbow_id
    assert main(["model", "check", str(out / "model.toml")]) == 0
    assert "warning" not in capsys.readouterr().err
    old = tmp_path / "old"
    shutil.copytree(out, old)
    table = json.loads(json.dumps(table))  # a copy: the fixture's is shared
    table["residual_rms"]["fit"]["identified"][1] = 1.37  # the user's
    (old / "identification.json").write_text(json.dumps(table))
    assert main(["model", "check", str(old / "model.toml")]) == 0
    said = capsys.readouterr()
    warned = said.err.strip().splitlines()
    assert len(warned) == 1 and "joint 2 (shoulder_2)" in warned[0], warned
    assert "1.37 N·m" in warned[0] and "identify again" in warned[0]
    assert "1 warnings" in said.out
