"""Which frames of a plain 7-DoF URDF can serve as the slave's shoulder, elbow, wrist, sensor and tool frames.

A URDF rarely names the points the slave's configuration control needs. What identifies them is geometry:
- the shoulder centre S is the point where the axes of joints 1, 2 and 3 meet (an S-R-S arm's spherical
  shoulder), the wrist centre W where the axes of joints 5, 6 and 7 meet;
- the elbow E is a point on the axis of joint 4 (psi measures E about the line S-W, so any point on the axis
  away from that line will do; the joint's own frame lies on it);
- the sensor and the tool ride on the last body; the tool is the frame farthest out along the flange.
Axes that meet keep meeting at every pose (each pair of neighbouring axes is fixed in the body between
them), so the positions are evaluated once, at a home pose. The result is a plain dict (the command prints it).
"""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pinocchio as pin

from teleop.controllers.robot_model import lock_joints
from teleop.controllers.robot_spec import LockedJoint
from teleop.errors import ModelError

ARM_JOINTS = 7
SENSOR_HINTS = {"jr3", "ft", "fts", "sensor", "force", "wrench"}  # whole words of a frame's name
FLANGE_HINTS = {"flange", "ee", "tool0"}


def _words(name: str) -> set[str]:
    return set(re.split(r"[^a-z0-9]+", name.lower()))


def _point_line_distance(p: np.ndarray, point: np.ndarray, axis: np.ndarray) -> float:
    d = p - point
    return float(np.linalg.norm(d - d.dot(axis) * axis))


def _closest_point_of_lines(p1, a1, p2, a2) -> np.ndarray | None:
    """Midpoint of the common perpendicular of two lines (None if parallel)."""
    w = p1 - p2
    b = float(a1.dot(a2))
    denom = 1.0 - b * b
    if denom < 1e-12:
        return None
    d, e = float(a1.dot(w)), float(a2.dot(w))
    s, t = (b * e - d) / denom, (e - b * d) / denom
    return 0.5 * ((p1 + s * a1) + (p2 + t * a2))


def _frames_moved_by(model: pin.Model, joint_names: set[str]) -> set[str]:
    """Names of the frames carried by the named joints or by joints after them (before those are locked)."""
    moved = set()
    for jid in range(1, model.njoints):
        j, chain = jid, set()
        while j > 0:
            chain.add(model.names[j])
            j = model.parents[j]
        if chain & joint_names:
            moved.update(f.name for f in model.frames if f.parentJoint == jid)
    return moved


def find_frames(urdf_path: Path, home_q_rad: tuple[float, ...] | None = None,
                locked: tuple[LockedJoint, ...] = (), tolerance_m: float = 1e-4) -> dict:
    """Frames of the URDF at the home pose (default: the middle of every joint range), the joint axes they
    lie on, the axis intersections, and a suggested frame set. ModelError if the arm is not 7 revolute joints."""
    urdf_path = Path(urdf_path)
    if not urdf_path.is_file():
        raise ModelError(f"{urdf_path.resolve()}: no such URDF file")
    try:
        model = pin.buildModelFromUrdf(str(urdf_path))
    except Exception as exc:
        raise ModelError(f"{urdf_path}: cannot be parsed as URDF: {exc}") from None
    moving = _frames_moved_by(model, {lj.name for lj in locked})  # fingers and the like: no tool, no sensor
    model = lock_joints(model, locked, str(urdf_path))
    names = [model.names[i] for i in range(1, model.njoints)]
    if len(names) != ARM_JOINTS or any(model.joints[i].nq != 1 for i in range(1, model.njoints)):
        raise ModelError(f"{urdf_path}: {len(names)} movable joints {names}; the slave needs {ARM_JOINTS} revolute "
                         "joints: lock the others with --lock NAME=VALUE")
    if home_q_rad is None:
        q = 0.5 * (model.lowerPositionLimit + model.upperPositionLimit)
    else:
        if len(home_q_rad) != ARM_JOINTS:
            raise ModelError(f"--home-q-rad: {len(home_q_rad)} values found, {ARM_JOINTS} wanted")
        q = np.array(home_q_rad, dtype=float)
    data = model.createData()
    pin.computeJointJacobians(model, data, q)
    pin.framesForwardKinematics(model, data, q)
    axes, points = [], []
    for j in range(1, model.njoints):
        axis = pin.getJointJacobian(model, data, j, pin.ReferenceFrame.WORLD)[3:, model.joints[j].idx_v]
        norm = float(np.linalg.norm(axis))
        if norm < 1e-9:
            raise ModelError(f"{urdf_path}: joint {model.names[j]} is not revolute")
        axes.append(axis / norm)
        points.append(np.array(data.oMi[j].translation))

    frames = []
    for fid, f in enumerate(model.frames):
        if f.name == "universe":
            continue
        p = np.array(data.oMf[fid].translation)
        on = [names[i] for i in range(ARM_JOINTS) if _point_line_distance(p, points[i], axes[i]) <= tolerance_m]
        frames.append({"name": f.name, "type": str(f.type).rsplit(".", 1)[-1], "body_joint": model.names[f.parentJoint],
                       "position_m": [round(float(v), 6) for v in p], "on_axes_of": on})

    def on_all(joint_names):
        return [f for f in frames if all(n in f["on_axes_of"] for n in joint_names)]

    def prefer_links(cands):  # a link (BODY) frame is what a reader of the URDF finds first
        return sorted(cands, key=lambda f: (f["type"] != "BODY", names.index(f["body_joint"])
                                            if f["body_joint"] in names else -1))

    shoulder_c, wrist_c = on_all(names[0:3]), on_all(names[4:7])
    elbow_c = [f for f in on_all([names[3]]) if f not in shoulder_c and f not in wrist_c]
    last = names[-1]
    flange = [f for f in frames if f["body_joint"] == last and f not in wrist_c and f["name"] not in moving]
    intersections = {}
    for role, idx in (("shoulder", (0, 1, 2)), ("wrist", (4, 5, 6))):
        a, b, c = idx
        x = _closest_point_of_lines(points[a], axes[a], points[b], axes[b])
        meets = x is not None and all(_point_line_distance(x, points[i], axes[i]) <= tolerance_m for i in idx)
        intersections[role] = {"joints": [names[i] for i in idx], "meet": bool(meets),
                               "point_m": None if x is None else [round(float(v), 6) for v in x]}
    suggestion = {}
    for role, cands in (("shoulder_frame", shoulder_c), ("elbow_frame", elbow_c), ("wrist_frame", wrist_c)):
        best = prefer_links(cands)
        suggestion[role] = best[0]["name"] if best else None
    wrist_p = np.array(intersections["wrist"]["point_m"] or points[6])
    sensors = [f for f in flange if _words(f["name"]) & SENSOR_HINTS]
    flanges = [f for f in flange if _words(f["name"]) & FLANGE_HINTS]
    by_reach = sorted(flange, key=lambda f: float(np.linalg.norm(np.array(f["position_m"]) - wrist_p)))
    suggestion["sensor_frame"] = (prefer_links(sensors) or prefer_links(flanges) or by_reach
                                  or [{"name": None}])[0]["name"]
    tool = by_reach[-1]["name"] if by_reach else None
    suggestion["tool_frame"] = tool if tool != suggestion["sensor_frame"] else None
    notes = []
    for role in ("shoulder", "wrist"):
        x = intersections[role]
        if not x["meet"]:
            notes.append(f"the axes of {', '.join(x['joints'])} do not meet in one point: not a spherical {role}")
        elif suggestion[f"{role}_frame"] is None:
            notes.append(f"no frame lies at the {role} centre {x['point_m']}: add a fixed link there in the URDF")
    if not sensors:
        notes.append("no frame is named like a force sensor: where the sensor sits elsewhere than the suggested "
                     "frame, add it with [robot.sensor_offset] (parent_frame, xyz_m, rpy_rad)")
    if suggestion["tool_frame"] is None:
        notes.append("no tool frame beyond the sensor: add one with [robot.tool_offset] (parent_frame, xyz_m, rpy_rad)")
    else:
        notes.append(f"the tool frame is the frame farthest out on the last body ({suggestion['tool_frame']}); for a "
                     "tool point beyond it (a gripper's fingertips, a probe) add [robot.tool_offset]")
    return {"urdf": str(urdf_path), "joints": names, "home_q_rad": [round(float(v), 6) for v in q],
            "tolerance_m": tolerance_m, "frames": frames, "intersections": intersections,
            "candidates": {"shoulder": [f["name"] for f in shoulder_c], "elbow": [f["name"] for f in elbow_c],
                           "wrist": [f["name"] for f in wrist_c], "flange": [f["name"] for f in flange]},
            "suggested": suggestion, "notes": notes}
