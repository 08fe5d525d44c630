"""Shared test helpers: Pinocchio models built from our own URDF export."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pinocchio as pin

import aanexo

SEVEN_DOF_TOML = (Path(__file__).parent / "data" / "seven_dof.toml").read_text()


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
