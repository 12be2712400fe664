"""The link lengths of ViSHaRD10, read from its URDF, and the checks of the structure its inverse function needs.

The inverse function (4)-(6) and the decoupling of translation from rotation hold exactly only for this
geometry (DESIGN.md section 5): all joint frames parallel to the base frame at q = 0; q1..q5 about z with
joint 1 at the base origin and links 1-4 along x (l1 = l2, l3 = l4); joint 6 at (0, l5h, -l5v) in body 5;
q6..q8 about y with links 6, 7 along z (l6 = l7); joint 9 at (0, -l8, 0) in body 8 with l8 = l5h, about x;
q10 about z at the same point; the handle frame at the q10 body origin. A URDF that differs raises
ModelError naming the joint or frame and what was expected.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from teleop.controllers.robot_model import RobotModel
from teleop.errors import ModelError

# Pinocchio's joint model per joint q1..q10: the axes the inverse function and R_handle rely on.
EXPECTED_AXES = ("z", "z", "z", "z", "z", "y", "y", "y", "x", "z")
_SHORTNAME = {"x": "JointModelRX", "y": "JointModelRY", "z": "JointModelRZ"}

LENGTH_TOLERANCE_M = 1e-9
ROTATION_TOLERANCE = 1e-12


@dataclass(frozen=True)
class ViSHaRD10Geometry:
    """Link lengths [m] of Table 1 (l2 = l1, l4 = l3, l7 = l6, l8 = l5h by structure)."""

    l1: float
    l3: float
    l5h: float
    l5v: float
    l6: float
    l8: float

    @classmethod
    def from_model(cls, robot: RobotModel, handle_role: str = "handle") -> "ViSHaRD10Geometry":
        """Lengths from the joint placements of `robot.model`; ModelError if the structure differs."""
        return read_geometry(robot.model, robot.frame_id(handle_role), str(robot.urdf_path))


def _fmt(v) -> str:
    return "(" + ", ".join(f"{float(x):.6g}" for x in v) + ")"


def read_geometry(model: pin.Model, handle_frame_id: int, where: str = "model") -> ViSHaRD10Geometry:
    """Check the structure of `model` and return its lengths; ModelError names the first thing that differs."""

    def fail(what: str):
        raise ModelError(f"{where}: not the ViSHaRD10 structure the inverse function (4)-(7) needs: {what}")

    if model.njoints != 11:
        fail(f"{model.njoints - 1} movable joints, expected 10 (q1..q10)")
    names = [model.names[i] for i in range(model.njoints)]
    for i in range(1, 11):
        if model.parents[i] != i - 1:
            fail(f"joint {names[i]} hangs from {names[model.parents[i]]}, expected {names[i - 1]} (a serial chain)")
        shortname = model.joints[i].shortname()
        axis = EXPECTED_AXES[i - 1]
        if shortname != _SHORTNAME[axis]:
            fail(f"joint {names[i]} is {shortname}, expected a revolute joint about +{axis} ({_SHORTNAME[axis]})")
        rotation = model.jointPlacements[i].rotation
        if np.max(np.abs(rotation - np.eye(3))) > ROTATION_TOLERANCE:
            fail(f"joint {names[i]}'s frame is rotated w.r.t. its parent, expected all joint frames parallel at q = 0")

    t = [None] + [model.jointPlacements[i].translation for i in range(1, 11)]

    def expect(i: int, pattern: str, mask: tuple[int, int, int]):
        # mask: 0 -> component must be zero, 1 -> free length
        for k in range(3):
            if mask[k] == 0 and abs(t[i][k]) > LENGTH_TOLERANCE_M:
                fail(f"joint {names[i]} sits at {_fmt(t[i])} in body {i - 1}, expected {pattern}")

    expect(1, "(0, 0, 0): joint 1 at the base origin", (0, 0, 0))
    for i, name in ((2, "l1"), (3, "l2"), (4, "l3"), (5, "l4")):
        expect(i, f"({name}, 0, 0): links 1-4 along x", (1, 0, 0))
    expect(6, "(0, l5h, -l5v)", (0, 1, 1))
    expect(7, "(0, 0, l6): link 6 along z", (0, 0, 1))
    expect(8, "(0, 0, l7): link 7 along z", (0, 0, 1))
    expect(9, "(0, -l8, 0)", (0, 1, 0))
    expect(10, "(0, 0, 0): the gimbal axes of q9 and q10 meet at the handle centre", (0, 0, 0))

    l1, l2, l3, l4 = t[2][0], t[3][0], t[4][0], t[5][0]
    l5h, l5v = t[6][1], -t[6][2]
    l6, l7 = t[7][2], t[8][2]
    l8 = -t[9][1]
    for name, value in (("l1", l1), ("l3", l3), ("l5h", l5h), ("l5v", l5v), ("l6", l6), ("l8", l8)):
        if not value > LENGTH_TOLERANCE_M:
            fail(f"{name} = {value:.6g} m, expected a positive length")
    for a, va, b, vb, why in (
        ("l2", l2, "l1", l1, "q1, q2 act as a prismatic joint along y by (4)"),
        ("l4", l4, "l3", l3, "q3, q4 act as a prismatic joint along x by (5)"),
        ("l7", l7, "l6", l6, "q6, q7 move the handle vertically only by (6)"),
        ("l8", l8, "l5h", l5h, "the handle centre lies on the axis of q5 only then"),
    ):
        if abs(va - vb) > LENGTH_TOLERANCE_M:
            fail(f"{a} = {va:.6g} m must equal {b} = {vb:.6g} m ({why})")

    frame = model.frames[handle_frame_id]
    if frame.parentJoint != 10:
        fail(f"handle frame {frame.name!r} is attached to joint {names[frame.parentJoint]}, expected {names[10]}")
    placement = frame.placement
    if (
        np.max(np.abs(placement.translation)) > LENGTH_TOLERANCE_M
        or np.max(np.abs(placement.rotation - np.eye(3))) > ROTATION_TOLERANCE
    ):
        fail(
            f"handle frame {frame.name!r} is offset from the q10 body origin by {_fmt(placement.translation)} "
            "or rotated, expected the identity (the handle centre P)"
        )
    return ViSHaRD10Geometry(float(l1), float(l3), float(l5h), float(l5v), float(l6), float(l8))
