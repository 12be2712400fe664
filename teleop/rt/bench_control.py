"""Benchmark of both sides' control steps at realistic states (the budgets of DESIGN.md section 11).

Each pipeline is stepped >= 10000 times along a moving, contact-making trajectory with perfect joint
tracking (the measured joints are the previous reference), exactly as the real-time node calls it: gc
frozen and disabled during the timed loop, as the node does after start-up. The floor is the Pinocchio
calls one step makes, timed alone with the same arguments: what no Python-side work can go below.
"""

from __future__ import annotations

import gc
import math
import os
import time
from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from teleop.controllers.master_params import MasterConfig
from teleop.controllers.master_pipeline import MasterPipeline
from teleop.controllers.models import master_model, slave_model
from teleop.controllers.slave_params import SlaveConfig
from teleop.controllers.messages import CommandMessage
from teleop.controllers.slave_pipeline import SlavePipeline
from teleop.controllers.wrench import world_wrench_to_sensor
from teleop.rt.realtime import RealtimeReport, apply_realtime, restore_normal_scheduling

BUDGET_P50_US = 100.0
ZERO6 = np.zeros(6)
BUDGET_P99_US = 250.0


@dataclass(frozen=True)
class StepTimes:
    p50_us: float
    p99_us: float
    max_us: float
    mean_us: float

    @classmethod
    def of(cls, ns: np.ndarray) -> "StepTimes":
        us = ns / 1000.0
        return cls(*(float(v) for v in (np.percentile(us, 50), np.percentile(us, 99), us.max(), us.mean())))


WARMUP_STEPS = 1000
# under SCHED_FIFO a loop that never sleeps is throttled by the kernel (sched_rt_runtime_us, 50 ms stalls
# each second); a node's loop sleeps most of each period, so the benchmark yields briefly now and then
YIELD_EVERY_STEPS = 200
YIELD_S = 0.002


def _timed(fn, steps: int, warmup: int = WARMUP_STEPS, prepare=None) -> np.ndarray:
    """fn(k) for k in range(steps), each call timed with perf_counter_ns, gc frozen and off.

    The first `warmup` calls run untimed (caches, branch predictors and the CPU clock settle, as they have in
    a node that has been running): fn must accept k in range(warmup + steps). prepare(k), if given, runs
    before each fn(k) outside the timing (the stand-in for the hardware that produces the step's inputs)."""
    out = np.empty(steps, dtype=np.int64)
    clock = time.perf_counter_ns
    gc.collect()
    gc.freeze()
    gc.disable()
    try:
        for k in range(warmup):
            if prepare is not None:
                prepare(k)
            fn(k)
        for k in range(steps):
            if k % YIELD_EVERY_STEPS == 0:
                time.sleep(YIELD_S)
            if prepare is not None:
                prepare(warmup + k)
            t0 = clock()
            fn(warmup + k)
            out[k] = clock() - t0
    finally:
        gc.enable()
        gc.unfreeze()
    return out


# the benchmark's handle motion: x_i(t) = A_i sin(w_i t) per axis [m, rad], a figure-eight with twists that
# keeps the slave inside its regular workspace
MOTION_AMPLITUDE = (0.1, 0.1, 0.05, 0.15, 0.1, 0.2)
MOTION_RATE_RAD_S = (0.7, 1.4, 0.9, 0.9, 0.6, 0.4)


def operator_wrench(k: int, dt: float, mass: tuple, damping: tuple) -> np.ndarray:
    """The hand's wrench that moves the admittance along the benchmark motion, whatever its gains:
    f = M x'' + D x' of x(t) = A sin(w t), per axis [N, N m] (the handle frame starts aligned with the world)."""
    t = k * dt
    return np.array([m * (-a * w * w * math.sin(w * t)) + d * (a * w * math.cos(w * t))
                     for m, d, a, w in zip(mass, damping, MOTION_AMPLITUDE, MOTION_RATE_RAD_S)])


def _admittance_gains(cfg: MasterConfig) -> tuple[tuple, tuple]:
    a = cfg.admittance
    return a.mass_kg + a.inertia_kg_m2, a.damping_n_s_per_m + a.damping_n_m_s_per_rad


def contact_wrench(k: int, dt: float) -> np.ndarray:
    """Intermittent contact at the slave's tool, world frame [N, N m]: pressing phases every 2 s."""
    t = k * dt
    press = max(0.0, math.sin(math.pi * t / 2.0))
    return np.array((1.0 * press, -0.5 * press, 15.0 * press, 0.05 * press, 0.02, 0.3 * press))


def bench_master(cfg: MasterConfig, steps: int) -> tuple[StepTimes, StepTimes, list]:
    """(step times, Pinocchio floor, the reference poses of every step: the slave's commands)."""
    model = master_model(cfg)
    pipe = MasterPipeline(cfg, model)
    dt = pipe.dt
    n = WARMUP_STEPS + steps
    mass, damping = _admittance_gains(cfg)
    feedback = [contact_wrench(k, dt) for k in range(n)]
    state = {"q": pipe.q_ref.copy(), "dq": np.zeros(model.n), "wrench": np.zeros(6)}
    poses = []
    sensor, handle = model.frame_id("sensor"), model.frame_id("handle")

    def hand(k):
        # the hand pushes back on what it feels, so the handle keeps to the benchmark motion (h_ext - h_r);
        # the JR3 reports it in its own frame, which turns with the handle
        world = operator_wrench(k, dt, mass, damping) + feedback[k]
        pin.framesForwardKinematics(model.model, model.data, state["q"])
        oMs, oMh = model.data.oMf[sensor], model.data.oMf[handle]
        state["wrench"] = world_wrench_to_sensor(oMs.rotation, oMs.translation - oMh.translation, world)

    def one(k):
        out = pipe.step(state["q"], state["dq"], state["wrench"], feedback[k])
        state["q"], state["dq"] = out.q_ref_rad, pipe.dq_ref
        poses.append((out.p_ref_m, out.quat_ref))  # fresh arrays each step: kept without a copy

    times = StepTimes.of(_timed(one, steps, prepare=hand))
    q, dq, a = state["q"], state["dq"], np.zeros(model.n)
    m, d = model.model, model.data

    def floor(_k):
        pin.framesForwardKinematics(m, d, q)
        pin.rnea(m, d, q, dq, a)

    return times, StepTimes.of(_timed(floor, steps)), poses


def bench_slave(cfg: SlaveConfig, steps: int, master_poses) -> tuple[StepTimes, StepTimes, SlavePipeline]:
    model = slave_model(cfg)
    pipe = SlavePipeline(cfg, model)
    dt = pipe.dt
    commands = [CommandMessage(p, qm, None, True, ZERO6, None, ZERO6) for p, qm in master_poses]
    wrenches = [contact_wrench(k, dt) for k in range(WARMUP_STEPS + steps)]
    state = {"q": pipe.q_d.copy(), "dq": np.zeros(model.n)}

    def one(k):
        pipe.step(state["q"], state["dq"], wrenches[k], commands[k % len(commands)])
        state["q"], state["dq"] = pipe.q_d, pipe.dq_d

    times = StepTimes.of(_timed(one, steps))
    floor = pipe.pinocchio_floor_call(state["q"], state["dq"])
    return times, StepTimes.of(_timed(lambda _k: floor(), steps)), pipe


def platform_jitter(steps: int) -> StepTimes:
    """A fixed workload (60 products of 7x7 matrices, ~50 us) timed like a step: its p99/p50 is what the
    machine alone adds to any step's tail, with no variation in the work itself."""
    a = np.random.default_rng(0).random((7, 7))

    def fixed(_k):
        for _ in range(60):
            a @ a

    return StepTimes.of(_timed(fixed, steps))


def run(master_cfg: MasterConfig, slave_cfg: SlaveConfig, steps: int = 10000, realtime: bool = True) -> dict:
    """The benchmark's JSON object (see README). With `realtime`, the timed loops run as the node's loop does:
    SCHED_FIFO, memory locked, pinned to the last CPU (each where permitted; what was applied is reported)."""
    rt = apply_realtime(cpus=(max(os.sched_getaffinity(0)),)) if realtime else RealtimeReport()
    try:
        master_times, master_floor, poses = bench_master(master_cfg, steps)
        slave_times, slave_floor, _ = bench_slave(slave_cfg, steps, poses)
        jitter = platform_jitter(steps)
    finally:
        if realtime:
            restore_normal_scheduling(rt)
    result = {
        "steps": steps,
        "slave_step_us_p50": round(slave_times.p50_us, 2),
        "slave_step_us_p99": round(slave_times.p99_us, 2),
        "slave_step_us_max": round(slave_times.max_us, 2),
        "master_step_us_p50": round(master_times.p50_us, 2),
        "master_step_us_p99": round(master_times.p99_us, 2),
        "master_step_us_max": round(master_times.max_us, 2),
        "slave_pinocchio_floor_us": round(slave_floor.p50_us, 2),
        "master_pinocchio_floor_us": round(master_floor.p50_us, 2),
        "platform_fixed_work_us_p50": round(jitter.p50_us, 2),
        "platform_fixed_work_us_p99": round(jitter.p99_us, 2),
        "slave_ik_iterations_per_cycle": slave_cfg.configuration_control.iterations_per_cycle,
        "realtime": rt.as_dict(),
        "budget_p50_us": BUDGET_P50_US,
        "budget_p99_us": BUDGET_P99_US,
    }
    result["within_budget"] = all(
        result[f"{side}_step_us_p50"] <= BUDGET_P50_US and result[f"{side}_step_us_p99"] <= BUDGET_P99_US
        for side in ("slave", "master")
    )
    return result
