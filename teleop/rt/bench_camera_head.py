"""`teleop bench camera-head`: what the camera head adds to the slave's cycle, timed per step.

- core: CameraHeadCore.step on a scripted head motion held at the tracker's 90 Hz (the mapping, the
  prediction, the rate-limited trajectory, the pointing error);
- hal: the host's CameraHeadDrives.read + write over python-can's in-process `virtual` bus, its simulated
  drives stepped outside the timed window (a cycle with the head's RPDOs + SYNC, every cycle_divider-th, and
  one without);
- decode: one HMD datagram decoded by the master's driver (HmdTracker.receive).
Each as p50/p99/max [us] over `steps` steps, with the fixed-work figure of `teleop bench control` (what the
machine alone adds). Normal scheduling: a figure, not a budget check.
"""

from __future__ import annotations

import time

import numpy as np

from teleop.controllers.camera_head_core import CameraHeadCore
from teleop.drivers import hmd_codec
from teleop.drivers.camera_head_config import CameraHeadConfig
from teleop.drivers.camera_head_drives import CameraHeadDrives
from teleop.drivers.hmd_config import HmdConfig
from teleop.drivers.hmd_tracker import HmdTracker
from teleop.rt.bench_control import platform_jitter
from teleop.sim_hw.camera_head_sim import CameraHeadSim
from teleop.sim_hw.head_motion import HeadMotion

PERIOD_NS = 1_000_000


def _stats(ns: list[int]) -> dict:
    a = np.array(ns) * 1e-3
    return {"p50": round(float(np.percentile(a, 50)), 2), "p99": round(float(np.percentile(a, 99)), 2),
            "max": round(float(a.max()), 2)}


def run(steps: int, progress=None) -> dict:
    clock = time.perf_counter_ns
    motion = HeadMotion("look-around")
    heads = [motion.orientation(np.floor(k * 1e-3 * 90.0) / 90.0) for k in range(steps)]
    cfg = CameraHeadConfig(interface="virtual", channel="teleop-bench-camera-head")
    core = CameraHeadCore(cfg.limits, PERIOD_NS)
    core_ns = []
    measured = np.zeros(3)
    for k in range(steps):
        t0 = clock()
        out = core.step(k * PERIOD_NS, measured, True, heads[k], True)
        core_ns.append(clock() - t0)
        measured = out.target_rad.copy()
    sim = CameraHeadSim(cfg, PERIOD_NS)
    host = CameraHeadDrives(cfg, PERIOD_NS)
    t_ns = [0]

    def idle():
        t_ns[0] += PERIOD_NS
        sim.step(t_ns[0])

    hal_ns = []
    try:
        host.configure(idle)
        host.activate()
        for k in range(steps):
            t = t_ns[0] + (k + 1) * PERIOD_NS
            t0 = clock()
            reading = host.read(t)
            host.write(t, reading.q_rad)
            hal_ns.append(clock() - t0)
            sim.step(t)
            if progress is not None and k % 1000 == 0:
                progress(k, steps)
        enabled = reading.enabled
    finally:
        host.close()
        sim.close()
    tracker = HmdTracker(HmdConfig(tracker_host="127.0.0.1", local_port=0))
    datagrams = [hmd_codec.pack_head_pose(k, k, heads[k].tolist()) for k in range(steps)]
    decode_ns = []
    for k, d in enumerate(datagrams):
        t0 = clock()
        tracker.receive(d, "127.0.0.1", k)
        decode_ns.append(clock() - t0)
    fixed = platform_jitter(min(steps, 2000))
    c, h, d = _stats(core_ns), _stats(hal_ns), _stats(decode_ns)
    return {"steps": steps, "cycle_divider": cfg.cycle_divider, "drives_enabled": bool(enabled),
            "core_step_us_p50": c["p50"], "core_step_us_p99": c["p99"], "core_step_us_max": c["max"],
            "hal_read_write_us_p50": h["p50"], "hal_read_write_us_p99": h["p99"], "hal_read_write_us_max": h["max"],
            "hmd_decode_us_p50": d["p50"], "hmd_decode_us_p99": d["p99"],
            "platform_fixed_work_us_p50": round(fixed.p50_us, 1), "platform_fixed_work_us_p99": round(fixed.p99_us, 1)}
