"""The Figs. 11-14 style plots: one legible PNG per quantity, master wrenches mapped into the slave frame."""

from __future__ import annotations

import math

import numpy as np
import pytest

from teleop.controllers import quaternion as quat
from teleop.rt import sim_plots
from teleop.sim_hw.cycle_record import PHASE_CONTACT, CycleRecord

PERIOD_S = 1e-3
SURFACE_Z_M = 0.40
K_ENV_N_PER_M = 5e3


def probing_record(n: int = 4000, screw: bool = False) -> CycleRecord:
    """Master command moves the tool down onto a surface and back; the slave follows with a lag, the contact
    force is the spring of the surface, the operator pushes what the slave measures (ideal force tracking)."""
    rec = CycleRecord(n, metadata={"scenario": "screw" if screw else "cone", "seed": 7, "period_s": PERIOD_S})
    t = np.arange(n) * PERIOD_S
    rec.t_s[:] = t
    T = t[-1]
    z_cmd = 0.45 - 0.08 * np.sin(math.pi * t / T) ** 2
    rec.slave_p_desired_m[:] = np.column_stack((0.63 + 0.02 * np.sin(2 * math.pi * t / T), 0.01 * t, z_cmd))
    lagged = np.vstack((np.repeat(rec.slave_p_desired_m[:1], 30, axis=0), rec.slave_p_desired_m[:-30]))
    rec.slave_p_compliant_m[:] = lagged
    tool = lagged.copy()
    tool[:, 2] = np.maximum(tool[:, 2], SURFACE_Z_M - (SURFACE_Z_M - tool[:, 2]).clip(0) * 0.05)
    rec.slave_p_tool_m[:] = tool
    depth = np.maximum(SURFACE_Z_M - tool[:, 2], 0.0)
    contact = depth > 0
    rec.phase[:] = np.where(contact, PHASE_CONTACT, 0)
    rec.env_in_contact[:] = contact
    f_z = K_ENV_N_PER_M * depth  # [N]; the tool pushes the surface down, so its wrench has f_z < 0
    rec.slave_wrench_measured[:] = 0.0
    rec.slave_wrench_measured[:, 2] = -f_z
    rec.slave_wrench_measured[:, 4] = 0.1 * f_z * 0.05
    rec.slave_wrench_true[:] = rec.slave_wrench_measured
    # the master base is turned 90 deg about z relative to the slave base: give the master's wrench in its frame
    R_sm = quat.to_matrix(quat.from_rotation_vector(np.array([0.0, 0.0, math.pi / 2])))
    w_s = rec.slave_wrench_measured + 0.3 * np.sin(40 * t)[:, None]
    rec.master_wrench_operator[:] = np.hstack((w_s[:, :3] @ R_sm, w_s[:, 3:] @ R_sm))
    rec.env_screw_turns[:] = np.cumsum(contact) * PERIOD_S * 0.8 if screw else 0.0
    return rec


R_SLAVE_MASTER = quat.to_matrix(quat.from_rotation_vector(np.array([0.0, 0.0, math.pi / 2])))


def test_master_wrench_in_slave_frame_rotates_force_and_torque_alike():
    w_m = np.array([[1.0, 2.0, 3.0, 0.1, 0.2, 0.3]])
    w_s = sim_plots.master_wrench_in_slave_frame(w_m, R_SLAVE_MASTER)
    # Rz(90 deg): x_master -> y_slave, y_master -> -x_slave
    np.testing.assert_allclose(w_s, [[-2.0, 1.0, 3.0, -0.2, 0.1, 0.3]], atol=1e-12)


def test_master_wrench_in_slave_frame_refuses_a_non_rotation():
    with pytest.raises(ValueError, match="rotation matrix"):
        sim_plots.master_wrench_in_slave_frame(np.zeros((1, 6)), 2.0 * np.eye(3))


def test_plot_run_writes_the_three_tracking_plots_as_png(tmp_path):
    paths = sim_plots.plot_run(probing_record(), tmp_path / "plots", R_SLAVE_MASTER)
    assert [p.name for p in paths] == ["position_tracking.png", "force_tracking.png", "torque_tracking.png"]
    for p in paths:
        assert p.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
        assert p.stat().st_size > 20_000  # curves, shading and text, not an empty canvas


def test_plot_run_adds_screw_turns_when_the_screw_turned(tmp_path):
    paths = sim_plots.plot_run(probing_record(screw=True), tmp_path, R_SLAVE_MASTER, prefix="screw_")
    assert [p.name for p in paths][-1] == "screw_screw_turns.png"
    assert all(p.name.startswith("screw_") and p.exists() for p in paths)


def test_force_plot_shows_master_and_slave_curves_that_coincide_after_the_rotation(tmp_path, monkeypatch):
    drawn, shaded = {}, {}
    original = sim_plots._finish

    def capture(fig, axes, rec, path):
        drawn[path.name] = [[line.get_ydata() for line in ax.get_lines()] for ax in axes]
        shaded[path.name] = [len(ax.collections) for ax in axes]
        return original(fig, axes, rec, path)

    monkeypatch.setattr(sim_plots, "_finish", capture)
    rec = probing_record()
    sim_plots.plot_force_tracking(rec, tmp_path, R_SLAVE_MASTER)
    noise = 0.3 * np.sin(40 * rec.t_s)
    for axis, (master, slave) in enumerate(drawn["force_tracking.png"]):
        np.testing.assert_allclose(slave, rec.slave_wrench_measured[:, axis])
        np.testing.assert_allclose(master - noise, slave, atol=1e-9)
    assert shaded["force_tracking.png"] == [1, 1, 1]  # the contact phases, on every axis


def test_a_record_of_fewer_than_two_cycles_is_refused(tmp_path):
    with pytest.raises(ValueError, match="at least 2 cycles"):
        sim_plots.plot_position_tracking(CycleRecord(1), tmp_path)
