"""The operator's tracked arm in a lockstep run (a scenario with an `elbow`): the scripted arm, its simulated
tracker's datagrams through the master's elbow tracker driver (receive(), no socket), and OperatorSwivel, whose
psi the runner passes to the master core as CoreRequests.psi_rad, as a node does with its tracker's reading.
The operator's own psi (the figures' reference) is computed from the arm's true points."""

from __future__ import annotations

import math

import numpy as np

from teleop.controllers.master_params import MasterConfig
from teleop.controllers.operator_swivel import OperatorSwivel
from teleop.controllers.slave_params import SlaveConfig
from teleop.controllers.swivel import swivel_angle
from teleop.drivers.elbow_tracker import ElbowTracker
from teleop.drivers.elbow_tracker_config import ElbowTrackerConfig
from teleop.errors import ConfigError
from teleop.sim_hw.elbow_tracker_sim import ElbowTrackerSim
from teleop.sim_hw.operator_arm import ArmGeometry, OperatorArm


def check_elbow_configs(master_cfg: MasterConfig, slave_cfg: SlaveConfig) -> None:
    """The master's elbow section must name the slave's swivel reference and clutch rotation: psi is sent in the
    slave's definition. ConfigError naming both keys when they differ."""
    e = master_cfg.elbow
    v_m = np.asarray(e.reference_vector_slave, float)
    v_s = np.asarray(slave_cfg.swivel.reference_vector, float)
    if not np.allclose(v_m / np.linalg.norm(v_m), v_s / np.linalg.norm(v_s), atol=1e-9):
        raise ConfigError(f"master elbow.reference_vector_slave = {list(e.reference_vector_slave)} differs from the "
                          f"slave's swivel.reference_vector = {list(slave_cfg.swivel.reference_vector)}; "
                          "allowed: the same direction")
    if not np.allclose(e.rotation_slave_master, slave_cfg.engagement.rotation_slave_master, atol=1e-12):
        raise ConfigError(f"master elbow.rotation_slave_master = {list(e.rotation_slave_master)} differs from the "
                          f"slave's engagement.rotation_slave_master = "
                          f"{list(slave_cfg.engagement.rotation_slave_master)}; allowed: the same rotation")


def scenario_arm(script, p_handle0_m, psi_slave0: float, reference_vector_master) -> OperatorArm:
    """The operator's arm of a scenario's elbow script: the shoulder at its offset from the handle's start, the
    swivel's waypoints taken from the phi at which the arm starts at the slave's psi (no jump at engage)."""
    p0 = tuple(float(x) for x in p_handle0_m)
    shoulder = tuple(a + b for a, b in zip(p0, script.shoulder_offset_m))
    geometry = ArmGeometry(p_shoulder_m=shoulder, anatomical_reference=script.anatomical_reference)
    phi0 = OperatorArm(geometry, ((0.0, 0.0),)).phi_for_psi(p0, psi_slave0, reference_vector_master)
    return OperatorArm(geometry, tuple((t, phi0 + offset) for t, offset in script.swivel))


class OperatorElbow:
    """The tracked arm of a scenario with an elbow; step(t_ns, p_handle) -> the psi the master sends."""

    def __init__(self, scenario, master_cfg: MasterConfig, slave_cfg: SlaveConfig, start, psi_slave0: float,
                 seed: int):
        check_elbow_configs(master_cfg, slave_cfg)
        self.swivel = OperatorSwivel(master_cfg.elbow)
        v = self.swivel.reference_vector_master
        self.arm = scenario_arm(scenario.elbow, start.p_handle_m, psi_slave0, v)
        self.tracker_sim = ElbowTrackerSim(self.arm, seed=int(np.random.default_rng([seed, 15]).integers(2**31)))
        self.tracker = ElbowTracker(ElbowTrackerConfig(tracker_host="127.0.0.1", local_port=0))
        self.period_ns = master_cfg.loop.period_ns
        self._v = v
        self.psi_sent: float | None = None
        self.operator_psi = math.nan

    def step(self, t_ns: int, p_handle_m) -> float | None:
        """One master cycle at t_ns with the handle (the wrist) at p_handle_m: the psi to send, or None."""
        p = tuple(float(x) for x in p_handle_m)
        data = self.tracker_sim.sample(t_ns, p)
        if data is not None:
            self.tracker.receive(data, t_ns)
        r = self.tracker.read(t_ns, self.period_ns)
        psi = self.swivel.update(r.p_shoulder_m, r.p_elbow_m, r.p_wrist_m, r.fresh, self.period_ns)
        self.psi_sent = psi if r.fresh else None  # a lost tracker: no psi, the slave holds (as the node does)
        s, e, w = self.arm.points(t_ns * 1e-9, p)
        self.operator_psi = swivel_angle(s, e, w, self._v)
        return self.psi_sent

    def record(self, rec, k: int) -> None:
        rec.operator_psi_rad[k] = self.operator_psi
        rec.master_psi_sent_rad[k] = math.nan if self.psi_sent is None else self.psi_sent
        rec.master_psi_held[k] = self.swivel.held
        rec.operator_swivel_distance_m[k] = self.swivel.singular_distance_m
