"""Model loading, saving, validation and argument checking from Python."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest
from helpers import full, seven_dof

import aanexo
from aanexo import Model, ModelError, load_model


@pytest.fixture
def paper() -> Model:
    return Model.paper()


def test_paper_model_facts(paper):
    assert paper.dof == 4
    assert paper.joint_names == ["shoulder_1", "shoulder_2", "shoulder_3", "elbow"]
    np.testing.assert_allclose(paper.masses, [1.398, 1.264, 1.306, 0.425])
    np.testing.assert_allclose(paper.effort_limits, 9.0)
    # SPEC §4: the plant (Table 2 / 1.2) needs m4 g a4 / 1.2 ≈ 1.03 N·m at 90° elbow flexion.
    plant = paper.scaled_inertia(1.2)
    assert isinstance(plant, Model)
    g = plant.gravity([0, 0, 0, np.pi / 2])
    assert g[3] == pytest.approx(0.425 * 9.81 * 0.297 / 1.2, rel=1e-12)
    warnings = paper.validate()
    assert len(warnings) == 2
    assert "shoulder_link_1" in warnings[0] and "forearm" in warnings[1]


def test_toml_round_trip_is_exact(paper, tmp_path):
    for m in (paper, seven_dof()):
        p = tmp_path / f"{m.name}.toml"
        m.to_toml(p)
        back = Model.from_toml(p)
        assert back.to_toml_string() == m.to_toml_string()
        assert back.to_urdf_string() == m.to_urdf_string()


def test_urdf_round_trip(paper, tmp_path):
    p = tmp_path / "paper.urdf"
    paper.to_urdf(p)
    u = Model.from_urdf(p)
    assert u.convention == "urdf" and u.dof == 4
    # URDF -> model -> URDF and URDF -> TOML -> URDF are text-identical ...
    assert u.to_urdf_string() == p.read_text()
    assert Model(u.to_toml_string(), "toml").to_urdf_string() == p.read_text()
    # ... and the dynamics of the DH model and its URDF agree to rounding.
    rng = np.random.default_rng(0)
    for _ in range(20):
        q, qd = rng.uniform(-3, 3, 4), rng.uniform(-2, 2, 4)
        for a, b in zip(paper.controller_terms(q, qd), u.controller_terms(q, qd), strict=True):
            np.testing.assert_allclose(a, b, rtol=0, atol=1e-13)


def test_urdf_fixed_joints_are_folded(paper):
    """Fixed joints mid-chain and at the tip, with massive children, fold into the moving links:
    the result matches Pinocchio, which lumps fixed children the same way, on the same URDF."""
    urdf = paper.to_urdf_string()
    extra = (
        '<link name="upper_arm_ext"><inertial><origin xyz="0.05 0.01 -0.02" rpy="0.3 0 0.2"/>'
        '<mass value="0.3"/><inertia ixx="0.002" ixy="0" ixz="0.0001" iyy="0.003" iyz="0" '
        'izz="0.001"/></inertial></link>'
        '<joint name="ext" type="fixed"><parent link="upper_arm"/><child link="upper_arm_ext"/>'
        '<origin xyz="0.02 -0.03 0.04" rpy="0.1 -0.2 0.3"/></joint>'
    )
    text = urdf.replace('<parent link="upper_arm"/>', '<parent link="upper_arm_ext"/>')
    text = text.replace("</robot>", extra + "</robot>")
    text = text.replace(
        '<link name="tool"/>',
        '<link name="tool"><inertial><mass value="0.15"/><inertia ixx="1e-4" ixy="0" ixz="0" '
        'iyy="1e-4" iyz="0" izz="1e-4"/></inertial></link>',
    )
    folded = Model(text, "urdf")
    assert folded.dof == 4
    np.testing.assert_allclose(folded.masses, paper.masses + [0, 0, 0.3, 0.15])
    pm = pin.buildModelFromXML(text)
    pd = pm.createData()
    rng = np.random.default_rng(4)
    for _ in range(20):
        q, qd, qdd = rng.uniform(-3, 3, 4), rng.uniform(-2, 2, 4), rng.uniform(-2, 2, 4)
        np.testing.assert_allclose(
            folded.rnea(q, qd, qdd), pin.rnea(pm, pd, q, qd, qdd), rtol=0, atol=1e-10
        )
        np.testing.assert_allclose(
            folded.mass_matrix(q), full(pin.crba(pm, pd, q)), rtol=0, atol=1e-10
        )


def test_urdf_moving_link_without_inertia_is_rejected(paper):
    text = paper.to_urdf_string()
    start = text.index('<link name="forearm">')
    end = text.index("</link>", start) + len("</link>")
    with pytest.raises(ModelError, match="link 'forearm': no <inertial>"):
        Model(text[:start] + '<link name="forearm"/>' + text[end:], "urdf")


def test_load_model_dispatch(paper, tmp_path):
    assert load_model("paper").to_toml_string() == paper.to_toml_string()
    paper.to_urdf(tmp_path / "m.urdf")
    assert load_model(tmp_path / "m.urdf").dof == 4
    with pytest.raises(ModelError, match="expected a .toml or .urdf"):
        load_model("robot.xml")
    with pytest.raises(ModelError, match="unknown bundled model"):
        Model.bundled("nope")


@pytest.mark.parametrize(
    ("old", "new", "message"),
    [
        ("mass = 0.425", "mass = 0.0", r"links\[3\] \(forearm\)\.mass: must be > 0 kg, got 0"),
        ("mass = 0.425", "mass = nan", r"\(forearm\)\.mass: must be > 0 kg, got NaN"),
        ("mass = 0.425", "", r"\(forearm\)\.mass: missing field"),
        ("ixx = 0.008", "ixx = -0.5", r"\(forearm\)\.inertia: must be positive-definite"),
        ("ixx = 0.008", "ixx = nan", r"\(forearm\)\.inertia: must be finite"),
        ('name = "forearm"', 'name = "forearm"\nwheels = 3', r"unknown key 'wheels'"),
        (
            'effort = 9.0 }\n\n[[links]]\nname = "shoulder_link_2"',
            'effort = -9.0 }\n\n[[links]]\nname = "shoulder_link_2"',
            r"links\[0\] \(shoulder_link_1\)\.limits\.effort: must be > 0",
        ),
        ("sign = -1.0", "sign = 2.0", r"\.dh\.sign: must be 1 or -1"),
        ("gravity = [0.0, 0.0, -9.81]", "gravity = [0.0, -9.81]", r"model\.gravity: expected 3"),
        ('convention = "dh"', 'convention = "urdf"', r"unknown key 'dh'"),
        ('name = "forearm"', 'name = "upper_arm"', r"duplicate link name 'upper_arm'"),
    ],
)
def test_validation_errors_name_file_link_and_field(tmp_path, old, new, message):
    text = aanexo._core.PAPER_MODEL_TOML
    assert old in text
    p = tmp_path / "bad.toml"
    p.write_text(text.replace(old, new, 1))
    with pytest.raises(ModelError, match=rf"^{p}: .*{message}"):
        Model.from_toml(p)


def test_non_symmetric_inertia_and_wrong_joint_count(tmp_path):
    text = aanexo._core.PAPER_MODEL_TOML.replace(
        "inertia = { ixx = 0.008, iyy = 0.029, izz = 0.022, "
        "ixy = 0.002, ixz = -0.011, iyz = -0.001 }",
        "inertia = [[0.008, 0.002, -0.011], [0.003, 0.029, -0.001], [-0.011, -0.001, 0.022]]",
    )
    with pytest.raises(ModelError, match=r"\(forearm\)\.inertia: must be symmetric"):
        Model(text, "toml")
    with pytest.raises(ModelError, match="links: a model needs at least one link"):
        Model('links = []\n[model]\nname = "x"\nconvention = "dh"\n', "toml")


def test_file_errors(tmp_path):
    with pytest.raises(ModelError, match="no such file"):
        Model.from_toml(tmp_path / "missing.toml")
    with pytest.raises(ModelError, match="is a directory"):
        Model.from_toml(tmp_path)
    (tmp_path / "bin.toml").write_bytes(b"\xff\xfe\x00")
    with pytest.raises(ModelError, match="not a text file"):
        Model.from_toml(tmp_path / "bin.toml")
    (tmp_path / "x.toml").write_text("[model\n")
    with pytest.raises(ModelError, match=r"x\.toml: invalid TOML"):
        Model.from_toml(tmp_path / "x.toml")
    (tmp_path / "x.urdf").write_text("<robot><link name='a'/>")
    with pytest.raises(ModelError, match=r"x\.urdf: not valid XML"):
        Model.from_urdf(tmp_path / "x.urdf")
    with pytest.raises(ValueError, match="format: expected 'toml' or 'urdf'"):
        Model("", "yaml")


def test_urdf_structure_errors():
    link = (
        '<link name="{n}"><inertial><mass value="1"/><inertia ixx="0.1" ixy="0" ixz="0" '
        'iyy="0.1" iyz="0" izz="0.1"/></inertial></link>'
    )
    joint = (
        '<joint name="{n}" type="{t}"><parent link="{p}"/><child link="{c}"/>'
        '<axis xyz="0 0 1"/><limit lower="-1" upper="1" effort="5" velocity="2"/></joint>'
    )
    base = '<link name="base"/>' + link.format(n="a") + link.format(n="b")
    branch = (
        base
        + joint.format(n="j1", t="revolute", p="base", c="a")
        + joint.format(n="j2", t="revolute", p="base", c="b")
    )
    with pytest.raises(ModelError, match="link 'base' has 2 child joints"):
        Model(f"<robot>{branch}</robot>", "urdf")
    missing = base + joint.format(n="j1", t="revolute", p="base", c="zz")
    with pytest.raises(ModelError, match="joint 'j1': link 'zz' is not defined"):
        Model(f"<robot>{missing}</robot>", "urdf")
    floating = (
        base
        + joint.format(n="j1", t="floating", p="base", c="a")
        + joint.format(n="j2", t="revolute", p="a", c="b")
    )
    with pytest.raises(ModelError, match="type 'floating' is not supported"):
        Model(f"<robot>{floating}</robot>", "urdf")
    ok = (
        base
        + joint.format(n="j1", t="continuous", p="base", c="a")
        + joint.format(n="j2", t="revolute", p="a", c="b")
    )
    m = Model(f"<robot>{ok}</robot>", "urdf")
    assert m.dof == 2 and np.isinf(m.limits[0, 0])
    with pytest.raises(ModelError, match="expected <robot>"):
        Model("<model/>", "urdf")


@pytest.mark.parametrize(
    ("q", "message"),
    [
        (np.zeros(3), r"q: expected shape \(4,\), got \(3,\)"),
        (np.zeros((2, 4)), r"q: expected shape \(4,\), got \(2, 4\)"),
        ([0.0, np.nan, 0.0, 0.0], "q: contains NaN or infinity"),
        (np.array([0, 0, np.inf, 0]), "q: contains NaN or infinity"),
    ],
)
def test_bad_arguments_raise_clear_errors(paper, q, message):
    with pytest.raises(ValueError, match=message):
        paper.mass_matrix(q)


def test_arguments_of_any_numeric_kind(paper):
    ref = paper.gravity(np.array([0.1, 0.2, 0.3, 0.4]))
    np.testing.assert_array_equal(paper.gravity([0.1, 0.2, 0.3, 0.4]), ref)
    np.testing.assert_array_equal(
        paper.gravity(np.array([0.1, 0.2, 0.3, 0.4], "f4")),
        paper.gravity(np.float32([0.1, 0.2, 0.3, 0.4]).astype(float)),
    )
    strided = np.array([0.1, 9, 0.2, 9, 0.3, 9, 0.4, 9])[::2]
    np.testing.assert_array_equal(paper.gravity(strided), ref)
    np.testing.assert_array_equal(paper.gravity(np.zeros(4, dtype=int)), paper.gravity(np.zeros(4)))
    with pytest.raises(TypeError, match="q: expected an array of 4 numbers"):
        paper.gravity(["a", "b", "c", "d"])
    with pytest.raises(ValueError, match=r"f_tip: expected shape \(6,\)"):
        paper.gravity(np.zeros(4), f_tip=np.zeros(3))


def test_point_mass_adds_its_gravity_torque(paper):
    heavier = paper.with_point_mass(3, 1.5, [0.297 * 0.57, 0.0, 0.0])
    q = [0, 0, 0, np.pi / 2]
    extra = heavier.gravity(q)[3] - paper.gravity(q)[3]
    assert extra == pytest.approx(1.5 * 9.81 * 0.297 * 0.43, rel=1e-12)
    assert heavier.masses[3] == pytest.approx(0.425 + 1.5)
    with pytest.raises(ValueError, match="point mass: need mass > 0"):
        paper.with_point_mass(3, -1.0, [0, 0, 0])
