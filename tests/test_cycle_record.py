"""The per-cycle record: preallocated columns of the documented shapes, filled by index, trimmed, compared."""

from __future__ import annotations

import numpy as np
import pytest

from teleop.sim_hw.cycle_record import FIELDS, PHASE_CONTACT, CycleRecord

N = 3000


def test_every_field_is_one_preallocated_column_of_its_documented_shape():
    rec = CycleRecord(N)
    expected = {
        "t_s": (N,), "phase": (N,), "engaged": (N,),
        "master_q_rad": (N, 10), "master_q_ref_rad": (N, 10), "master_current_a": (N, 10),
        "master_p_handle_m": (N, 3), "master_quat_handle": (N, 4), "master_p_ref_m": (N, 3),
        "master_quat_ref": (N, 4), "master_wrench_operator": (N, 6), "master_wrench_displayed": (N, 6),
        "slave_q_rad": (N, 7), "slave_q_d_rad": (N, 7), "slave_current_a": (N, 7), "slave_p_tool_m": (N, 3),
        "slave_quat_tool": (N, 4), "slave_p_desired_m": (N, 3), "slave_quat_desired": (N, 4),
        "slave_p_compliant_m": (N, 3), "slave_quat_compliant": (N, 4), "slave_psi_rad": (N,),
        "slave_psi_desired_rad": (N,), "slave_wrench_measured": (N, 6), "slave_wrench_true": (N, 6),
        "link_command_age_cycles": (N,), "link_feedback_age_cycles": (N,), "link_lost_command": (N,),
        "link_lost_feedback": (N,), "env_in_contact": (N,), "env_screw_turns": (N,),
            "master_state": (N,), "slave_state": (N,),
    }
    assert {f.name: getattr(rec, f.name).shape for f in FIELDS} == expected
    assert rec.phase.dtype == np.int8 and rec.engaged.dtype == np.bool_
    assert rec.link_command_age_cycles.dtype.kind == "i" and rec.link_lost_feedback.dtype == np.bool_
    assert len(rec) == rec.n_cycles == N


def test_joint_counts_follow_the_robots():
    rec = CycleRecord(5, n_master_joints=6, n_slave_joints=8)
    assert rec.master_q_rad.shape == (5, 6) and rec.slave_current_a.shape == (5, 8)


def test_unset_floats_are_nan_and_flags_and_counters_start_at_zero():
    rec = CycleRecord(4)
    for f, col in rec.columns():
        if col.dtype.kind == "f":
            assert np.isnan(col).all(), f.name
        else:
            assert (col == 0).all(), f.name


def test_filling_cycles_copies_into_the_preallocated_rows():
    rec = CycleRecord(N)
    buffers = {f.name: col.__array_interface__["data"][0] for f, col in rec.columns()}
    q = np.zeros(7)
    for k in range(N):
        q[:] = 0.001 * k
        rec.t_s[k] = 1e-3 * k
        rec.slave_q_rad[k] = q  # the caller reuses q: the record must keep its own copy
        rec.put(k, phase=PHASE_CONTACT if k % 2 else 0, engaged=True, slave_p_tool_m=(k, 0.0, 1.0))
    q[:] = -1.0
    np.testing.assert_array_equal(rec.slave_q_rad[:, 3], 0.001 * np.arange(N))
    np.testing.assert_array_equal(rec.phase[:4], [0, 1, 0, 1])
    assert rec.engaged.all() and rec.slave_p_tool_m[7, 0] == 7.0
    assert {f.name: col.__array_interface__["data"][0] for f, col in rec.columns()} == buffers


def test_put_names_the_unknown_field():
    with pytest.raises(KeyError, match="slave_q_deg"):
        CycleRecord(2).put(0, slave_q_deg=np.zeros(7))


def test_trim_keeps_the_cycles_run_as_views():
    rec = CycleRecord(N)
    rec.t_s[:] = np.arange(N)
    before = rec.master_q_rad
    assert rec.trim(1200) is rec
    assert rec.n_cycles == 1200 and rec.t_s[-1] == 1199.0
    assert all(len(col) == 1200 for _, col in rec.columns())
    assert np.shares_memory(rec.master_q_rad, before)


@pytest.mark.parametrize("n_run", [-1, N + 1])
def test_trim_refuses_a_count_outside_the_record(n_run):
    with pytest.raises(ValueError, match=rf"\[0, {N}\]"):
        CycleRecord(N).trim(n_run)


@pytest.mark.parametrize("n", [-1, 2.5, True, "10"])
def test_the_record_refuses_a_bad_cycle_count(n):
    with pytest.raises(ValueError, match="n_cycles"):
        CycleRecord(n)


def test_first_difference_is_none_for_equal_records_and_nan_equals_nan():
    a, b = CycleRecord(10, metadata={"seed": 1}), CycleRecord(10, metadata={"seed": 2})
    for rec in (a, b):
        rec.t_s[:] = np.arange(10) * 1e-3
        rec.slave_wrench_measured[3, 2] = -4.5
    assert a.first_difference(b) is None and a.equal(b)  # slave_psi_rad etc. are NaN in both


def test_first_difference_names_the_field_and_cycle():
    a, b = CycleRecord(10), CycleRecord(10)
    b.slave_quat_tool[6, 2] = 0.5
    assert a.first_difference(b).startswith("slave_quat_tool differs first at cycle 6")
    assert not a.equal(b)
    assert "cycles" in a.first_difference(CycleRecord(9))


def test_metadata_is_the_records_own_copy():
    md = {"scenario": "cone", "seed": 3}
    rec = CycleRecord(1, metadata=md)
    md["seed"] = 4
    assert rec.metadata == {"scenario": "cone", "seed": 3}


def test_packed_columns_keep_their_values_and_one_concatenate_fills_them_all():
    rec = CycleRecord(6, n_master_joints=10, n_slave_joints=7)
    rec.slave_q_rad[2] = np.arange(7.0)
    names = ("slave_q_rad", "slave_psi_rad", "slave_p_tool_m", "t_s")
    block = rec.pack("slave", names)
    assert block.shape == (6, 7 + 1 + 3 + 1)
    np.testing.assert_array_equal(rec.slave_q_rad[2], np.arange(7.0))  # kept
    assert np.isnan(rec.slave_psi_rad[0]) and rec.slave_psi_rad.shape == (6,)
    for name in names:
        assert np.shares_memory(getattr(rec, name), block)
    np.concatenate((np.full(7, 1.5), (2.5,), (3.0, 4.0, 5.0), (0.004,)), out=block[4])
    assert rec.slave_q_rad[4].tolist() == [1.5] * 7 and rec.slave_psi_rad[4] == 2.5
    assert rec.slave_p_tool_m[4].tolist() == [3.0, 4.0, 5.0] and rec.t_s[4] == 0.004
    rec.trim(5)
    assert rec.packed["slave"][1].shape[0] == 5 and rec.t_s.shape == (5,)
    with pytest.raises(KeyError, match="phase"):
        rec.pack("bad", ("phase",))  # an int8 column cannot join a float block
