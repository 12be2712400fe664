"""The command a slave uses while the master's packets are late: the last one, moved on by its own twist.

Two 1 kHz loops on clocks of their own exchange packets whose arrival drifts across the receiver's read: some cycles
find no new command, the next finds it. Held as it is, the master's reference stands still for a cycle and then
moves two periods at once; the slave's joint reference, differentiated twice for its feedforward (slave_pipeline.py:
dq_d, ddq_d), then gets a velocity dip and an acceleration spike of about v / dt each time, which in stiff contact
drove the arm into oscillation. Measured in the lockstep simulation (`teleop sim exploration --processes 1 --set
link.loss_probability=0.2`, 5898 cycles without a new command): held as it is, position rms 3.78 mm, peak contact
force 51.5 N, contact not stable; extrapolated, 0.045 mm, 9.1 N, stable (without loss: 0.044 mm, 9.5 N).

So while HOLDING (link_loss.py) the command's pose is carried on by the master's reference twist, which every command
holds (the admittance's v and w, the derivatives of that pose), over the cycles since it arrived; from DAMPING on it
stays where that ended (no jump back), and at the safe stop the command is dropped as before. With
`[link_loss] extrapolate_hold = false` the command is held as it is. The largest carry at the default 10 ms hold is
10 ms of the operator's motion (5 mm at 0.5 m/s).
"""

from __future__ import annotations

import math

import numpy as np

from teleop.controllers import quaternion as quat
from teleop.controllers.messages import CommandMessage


def extrapolated(command: CommandMessage, horizon_s: float) -> CommandMessage:
    """`command` with its pose carried on by its twist for horizon_s [s]: p + v h, and exp(h w) * Q (w in the master
    base frame, as v and p). The other fields are the command's own. horizon_s 0, or a zero twist: the same pose."""
    if horizon_s <= 0.0:
        return command
    v = command.twist_master
    vx, vy, vz, wx, wy, wz = v.tolist()
    if not (vx or vy or vz or wx or wy or wz):
        return command
    p = command.p_master_m + v[:3] * horizon_s
    q = command.quat_master
    if wx or wy or wz:
        q = quat.integrate_world(q, v[3:], horizon_s)
    if not (math.isfinite(p.dot(p)) and math.isfinite(q.dot(q))):  # a non-finite twist: held as it is
        return command
    return command._replace(p_master_m=p, quat_master=np.asarray(q))
