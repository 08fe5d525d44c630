"""The regressor τ = Y π, the inertial and joint parameters, friction and armature, against
Pinocchio (an independent implementation, loading our URDF export) and against our own RNEA."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest
from helpers import pinocchio_of, seven_dof

import aanexo
from aanexo import ModelError

N_STATES = 60


def states(n: int, count: int = N_STATES, seed: int = 3):
    rng = np.random.default_rng(seed)
    return (
        rng.uniform(-np.pi, np.pi, (count, n)),
        rng.uniform(-3, 3, (count, n)),
        rng.uniform(-5, 5, (count, n)),
    )


def random_physical(model: aanexo.Model, seed: int) -> aanexo.Model:
    """The model's kinematics with random physical bodies: mass, COM, and an inertia whose
    principal moments satisfy the triangle inequality, rotated at random."""
    rng = np.random.default_rng(seed)
    pi = []
    for _ in range(model.dof):
        m = rng.uniform(0.2, 3.0)
        c = rng.uniform(-0.15, 0.15, 3)
        a, b = rng.uniform(0.002, 0.05, 2)
        moments = np.array([a, b, rng.uniform(abs(a - b), a + b)])
        r, _ = np.linalg.qr(rng.normal(size=(3, 3)))
        ic = r @ np.diag(moments) @ r.T
        io = ic + m * (c @ c * np.eye(3) - np.outer(c, c))
        pi += [m, *(m * c), io[0, 0], io[0, 1], io[1, 1], io[0, 2], io[1, 2], io[2, 2]]
    return model.with_parameters(np.array(pi))


@pytest.fixture(params=["paper", "seven"])
def model(request) -> aanexo.Model:
    return aanexo.Model.paper() if request.param == "paper" else seven_dof()


def test_y_times_pi_is_pinocchio_rnea_and_the_other_way_round(model):
    pm, pd, _ = pinocchio_of(model)
    pi = model.dynamic_parameters()
    pi_pin = np.concatenate([pm.inertias[i].toDynamicParameters() for i in range(1, pm.njoints)])
    worst_ours = worst_pin = 0.0
    for q, qd, qdd in zip(*states(model.dof), strict=True):
        y = model.regressor(q, qd, qdd)
        assert y.shape == (model.dof, 10 * model.dof)
        worst_ours = max(worst_ours, np.abs(y @ pi - pin.rnea(pm, pd, q, qd, qdd)).max())
        y_pin = pin.computeJointTorqueRegressor(pm, pd, q, qd, qdd)
        worst_pin = max(worst_pin, np.abs(y_pin @ pi_pin - model.rnea(q, qd, qdd)).max())
    assert worst_ours < 1e-10 and worst_pin < 1e-10, (worst_ours, worst_pin)


def test_the_regressor_is_pinocchios_where_the_frames_agree():
    # The paper's model: every joint turns about its link frame's z, as in the URDF export.
    model = aanexo.Model.paper()
    pm, pd, _ = pinocchio_of(model)
    pi_pin = np.concatenate([pm.inertias[i].toDynamicParameters() for i in range(1, pm.njoints)])
    np.testing.assert_allclose(model.dynamic_parameters(), pi_pin, rtol=0, atol=1e-12)
    for q, qd, qdd in zip(*states(4), strict=True):
        y_pin = pin.computeJointTorqueRegressor(pm, pd, q, qd, qdd)
        np.testing.assert_allclose(model.regressor(q, qd, qdd), y_pin, rtol=0, atol=1e-9)


@pytest.mark.parametrize("seed", [1, 2, 3])
def test_y_times_pi_is_rnea_on_random_physical_models(model, seed):
    phys = random_physical(model, seed)
    assert phys.validate() == [] or all("triangle" not in w for w in phys.validate())
    q, qd, qdd = states(phys.dof, seed=seed)
    y = phys.regressor(q, qd, qdd)  # N states stacked
    tau = np.concatenate([phys.rnea(*s) for s in zip(q, qd, qdd, strict=True)])
    assert np.abs(y @ phys.dynamic_parameters() - tau).max() < 1e-10


def test_parameters_round_trip_and_errors(model):
    pi = model.dynamic_parameters()
    back = model.with_parameters(pi)
    np.testing.assert_allclose(back.dynamic_parameters(), pi, rtol=1e-12, atol=1e-15)
    assert type(back) is type(model)
    with pytest.raises(ModelError, match=r"expected \d+ \(10 per body\)"):
        model.with_parameters(pi[:-1])
    bad = pi.copy()
    bad[0] = -1.0
    with pytest.raises(ModelError, match=r"links\[0\].*mass"):
        model.with_parameters(bad)
    bad = pi.copy()
    bad[4:10] = [-1, 0, 1, 0, 0, 1]  # Ixx < 0 about the origin: no body has it
    with pytest.raises(ModelError, match="positive-definite"):
        model.with_parameters(bad)
    with pytest.raises(ValueError, match=r"qdd: expected shape"):
        model.regressor(np.zeros(model.dof), np.zeros(model.dof), np.zeros(model.dof + 1))


FRICTION = "friction = { viscous = 0.35, coulomb = 0.2 }\narmature = 0.015\n"


def with_friction(model: aanexo.Model) -> aanexo.Model:
    text = model.to_toml_string().replace("\n[[links]]", "\n[[links]]")
    parts = text.split("[[links]]")
    parts = [parts[0]] + [p.rstrip("\n") + "\n" + FRICTION + "\n" for p in parts[1:]]
    return aanexo.Model("[[links]]".join(parts), "toml")


def test_friction_and_armature_are_columns_of_the_joint_regressor(model):
    fr = with_friction(model)
    pj = fr.joint_parameters()
    np.testing.assert_array_equal(pj, np.tile([0.35, 0.2, 0.015], model.dof))
    q, qd, qdd = states(fr.dof)
    y = fr.regressor(q, qd, qdd)
    yj = fr.joint_regressor(qd, qdd)
    tau = np.concatenate([fr.rnea(*s) for s in zip(q, qd, qdd, strict=True)])
    assert np.abs(y @ fr.dynamic_parameters() + yj @ pj - tau).max() < 1e-10
    eps = aanexo._core.COULOMB_EPSILON
    np.testing.assert_allclose(yj[0, :3], [qd[0, 0], np.tanh(qd[0, 0] / eps), qdd[0, 0]])
    # Armature is on M's diagonal; Pinocchio's model.armature is the same idea.
    pm, pd, _ = pinocchio_of(fr)
    pm.armature = np.full(fr.dof, 0.015)
    np.testing.assert_allclose(fr.mass_matrix(q[0]), pin.crba(pm, pd, q[0]), atol=1e-12)
    # Forward dynamics inverts the RNEA with friction.
    np.testing.assert_allclose(
        fr.forward_dynamics(q[0], qd[0], fr.rnea(q[0], qd[0], qdd[0])), qdd[0], atol=1e-9
    )


def test_friction_reads_and_writes_in_toml_and_urdf(model):
    fr = with_friction(model)
    again = aanexo.Model(fr.to_toml_string(), "toml")
    np.testing.assert_array_equal(again.joint_parameters(), fr.joint_parameters())
    urdf = fr.to_urdf_string()
    assert '<dynamics damping="0.35" friction="0.2"/>' in urdf
    pm = pin.buildModelFromXML(urdf)
    np.testing.assert_allclose(pm.damping, 0.35)
    np.testing.assert_allclose(pm.friction, 0.2)
    back = aanexo.Model(urdf, "urdf")
    # URDF has no armature.
    np.testing.assert_array_equal(back.joint_parameters(), np.tile([0.35, 0.2, 0.0], model.dof))
    bad = fr.to_toml_string().replace("viscous = 0.35", "viscous = -0.35", 1)
    with pytest.raises(ModelError, match=r"links\[0\] .*friction.viscous: must be a finite"):
        aanexo.Model(bad, "toml")
    bad = fr.to_toml_string().replace("coulomb = 0.2", "coulomb = 0.2, stiction = 1", 1)
    with pytest.raises(ModelError, match="unknown key 'stiction'"):
        aanexo.Model(bad, "toml")


def test_a_fixed_branch_is_folded_into_its_parent():
    """A lab's URDF: an IMU and a marker on fixed joints off the forearm, and a DH frame off the
    upper arm. Pinocchio merges fixed bodies into their parent too: the dynamics agree."""
    base = aanexo.Model.paper().to_urdf_string()
    extra = (
        '<link name="imu"><inertial><origin xyz="0.01 0.02 0.03" rpy="0 0 0"/>'
        '<mass value="0.12"/><inertia ixx="1e-4" ixy="0" ixz="0" iyy="1e-4" iyz="0" izz="1e-4"/>'
        "</inertial></link>"
        '<joint name="imu_joint" type="fixed"><parent link="forearm"/><child link="imu"/>'
        '<origin xyz="0.1 0 0.02" rpy="0 0.3 0"/></joint>'
        '<link name="marker"/>'
        '<joint name="marker_joint" type="fixed"><parent link="imu"/><child link="marker"/>'
        '<origin xyz="0 0 0.05" rpy="0 0 0"/></joint>'
        '<link name="dh3"><inertial><mass value="0.3"/>'
        '<inertia ixx="2e-4" ixy="0" ixz="0" iyy="2e-4" iyz="0" izz="2e-4"/></inertial></link>'
        '<joint name="dh3_joint" type="fixed"><parent link="upper_arm"/><child link="dh3"/>'
        '<origin xyz="0 0.2 0" rpy="0.5 0 0"/></joint>'
    )
    text = base.replace("</robot>", extra + "</robot>")
    ours = aanexo.Model(text, "urdf")
    assert ours.dof == 4
    pm = pin.buildModelFromXML(text)
    pd = pm.createData()
    total = sum(pm.inertias[i].mass for i in range(1, pm.njoints))
    np.testing.assert_allclose(ours.masses.sum(), total, rtol=1e-12)
    for q, qd, qdd in zip(*states(4, count=20), strict=True):
        np.testing.assert_allclose(ours.rnea(q, qd, qdd), pin.rnea(pm, pd, q, qd, qdd), atol=1e-10)
    # Two moving branches are still refused.
    two = base.replace(
        "</robot>",
        '<link name="x"><inertial><mass value="1"/><inertia ixx="0.1" ixy="0" ixz="0" '
        'iyy="0.1" iyz="0" izz="0.1"/></inertial></link><joint name="jx" type="revolute">'
        '<parent link="upper_arm"/><child link="x"/><axis xyz="0 0 1"/>'
        '<limit lower="-1" upper="1" effort="5" velocity="2"/></joint></robot>',
    )
    with pytest.raises(ModelError, match="link 'upper_arm' has 2 child joints that lead to"):
        aanexo.Model(two, "urdf")


def test_a_link_with_two_parents_is_a_loop_not_a_hang():
    text = aanexo.Model.paper().to_urdf_string()
    loop = text.replace(
        "</robot>",
        '<joint name="back" type="fixed"><parent link="forearm"/><child link="upper_arm"/>'
        "</joint></robot>",
    )
    with pytest.raises(ModelError, match="link 'upper_arm' is the child of 2 joints"):
        aanexo.Model(loop, "urdf")
