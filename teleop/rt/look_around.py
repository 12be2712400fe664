"""`teleop sim look-around`: the camera head following the operator's head, in the lockstep simulation of the
whole system (rt/lockstep.py) with its vision halves (rt/vision_sides.py).

The chain, each link of it the production code on the bytes it carries:

  master: the simulated HMD tracker (sim_hw/hmd_tracker_sim.py) samples the scripted head motion at its rate
          and emits hmd_codec datagrams; the HMD driver (drivers/hmd_tracker.py) takes them (handed over in
          memory, the same path read() feeds from its socket) -> the head orientation, or None when stale;
          MasterCore puts it (CoreRequests.quat_head) into the command, which carries it (FLAG_HEAD);
  link:   the in-memory link (delay, loss from the simulation's config) carrying the encoded packets;
  slave:  the slave's LinkSession checks the packet; beside the SlaveCore, the camera-head core
          (controllers/camera_head_core.py) takes the same command, runs the slave's loss policy and maps the
          head to pan, tilt, roll targets; the CSP drives' host driver (drivers/camera_head_drives.py) sends them
          over python-can (the `virtual` interface, in-process) to the simulated drives and head
          (sim_hw/camera_head_sim.py).

The arms run as in every scenario; the operator holds the handle still (LOOK_AROUND) and engages at
ENGAGE_AT_S, with the camera head parked away from where the head looks, so the run shows the engage too.
Nothing sleeps and nothing reads a clock: bit-for-bit repeatable for a seed.
"""

from __future__ import annotations

import numpy as np

from teleop.rt.lockstep import LockstepSimulation
from teleop.rt.vision_sides import VisionRecord, VisionSides
from teleop.sim_hw.scenarios import ZERO, Scenario, Waypoint

ENGAGE_AT_S = 0.2
CAMERA_START_DEG = (20.0, -10.0, 5.0)
"""Where the camera head is parked at the start: away from the head's first orientation (straight ahead)."""


def look_around_scenario(duration_s: float) -> Scenario:
    """The arms' part: the hand holds the handle still for duration_s, the clutch engaged from ENGAGE_AT_S."""
    return Scenario("look-around", "the operator looks around (scan, quick turns), the hand holding still",
                    duration_s, (), (Waypoint(0.0, ZERO), Waypoint(duration_s, ZERO)),
                    released=((0.0, ENGAGE_AT_S),))


def build_look_around(master, slave, sim, motion, camera_head, hmd, duration_s: float, n_cycles: int
                      ) -> tuple[LockstepSimulation, VisionSides]:
    """The lockstep simulation with its vision halves (close the VisionSides when done)."""
    scenario = look_around_scenario(duration_s)
    policy = sim.link.policy(slave.link_loss)
    vision = VisionSides(motion, camera_head, hmd, slave.loop.period_ns, policy, n_cycles,
                         np.radians(CAMERA_START_DEG), sim.substeps)
    try:
        return LockstepSimulation(master, slave, sim, scenario, vision=vision), vision
    except Exception:
        vision.close()
        raise


__all__ = ["CAMERA_START_DEG", "ENGAGE_AT_S", "VisionRecord", "build_look_around", "look_around_scenario"]
