"""The RobotModel of each side, built from its validated config."""

from __future__ import annotations

from pathlib import Path

from teleop.controllers.master_params import MasterConfig
from teleop.controllers.robot_model import RobotModel
from teleop.controllers.slave_params import SlaveConfig


def master_model(cfg: MasterConfig) -> RobotModel:
    """ViSHaRD10 model with frames 'handle' and 'sensor'."""
    r = cfg.robot
    return RobotModel(Path(r.urdf), r.joints, {"handle": r.handle_frame, "sensor": r.sensor_frame},
                      locked=r.locked_joints)


def slave_model(cfg: SlaveConfig) -> RobotModel:
    """Slave model with frames 'shoulder', 'elbow', 'wrist', 'sensor' and 'tool'."""
    r = cfg.robot
    frames = {
        "shoulder": r.shoulder_frame,
        "elbow": r.elbow_frame,
        "wrist": r.wrist_frame,
        "sensor": r.sensor_frame,
        "tool": r.tool_frame,
    }
    added = {name: offset for name, offset in ((r.sensor_frame, r.sensor_offset), (r.tool_frame, r.tool_offset))
             if offset is not None}
    return RobotModel(Path(r.urdf), r.joints, frames, locked=r.locked_joints, added_frames=added)
