"""Shared test helpers: Pinocchio models built from our own URDF export."""

from __future__ import annotations

import numpy as np
import pinocchio as pin

import aanexo

SEVEN_DOF_TOML = """
[model]
name = "seven"
convention = "urdf"
tool = { xyz = [0.05, 0.0, 0.1], rpy = [0.0, 0.3, 0.0] }
"""
_AXES = [
    "[0, 0, 1]",
    "[0, 1, 0]",
    "[0, 0, -1]",
    "[1, 0, 0]",
    "[0, 0.6, 0.8]",
    "[0, 1, 0]",
    "[0, 0, 1]",
]
for _i, _ax in enumerate(_AXES):
    SEVEN_DOF_TOML += f"""
[[links]]
name = "l{_i}"
joint = "j{_i}"
origin = {{ xyz = [0.0{_i}, 0.1, 0.2], rpy = [0.{_i}, -0.2, 0.1] }}
axis = {_ax}
mass = {1.0 + 0.3 * _i}
com = [0.02, -0.01, 0.1]
inertia = {{ ixx = 0.02, iyy = 0.03, izz = 0.015, ixy = 0.001, ixz = -0.002, iyz = 0.0005 }}
limits = {{ lower = -3.0, upper = 3.0, velocity = 5.0, effort = 50.0 }}
"""


def seven_dof() -> aanexo.Model:
    return aanexo.Model(SEVEN_DOF_TOML, "toml")


def pinocchio_of(model: aanexo.Model):
    """Pinocchio's model and data from our URDF export, and the id of the tool frame."""
    pm = pin.buildModelFromXML(model.to_urdf_string())
    assert pm.nq == model.dof and pm.nv == model.dof
    return pm, pm.createData(), pm.getFrameId("tool")


def pin_fext(pm, tool_id: int, f_tip: np.ndarray):
    """Our F_tip (robot on environment, (m, f) in the tool frame) as Pinocchio's fext: the force
    on the last body, (linear, angular), in its joint frame."""
    fext = [pin.Force.Zero() for _ in range(pm.njoints)]
    frame = pm.frames[tool_id]
    on_robot = pin.Force(-f_tip[3:], -f_tip[:3])
    fext[frame.parentJoint] = frame.placement.act(on_robot)
    return fext


def full(m: np.ndarray) -> np.ndarray:
    """Pinocchio's CRBA fills the upper triangle only."""
    return np.triu(m) + np.triu(m, 1).T
