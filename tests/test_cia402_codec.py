"""CiA 402 / CANopen frames round-trip, and the statusword state machine of host and drive agree."""

from __future__ import annotations

import itertools

import pytest

from teleop.drivers import cia402_codec as co
from teleop.drivers.cia402_codec import State


@pytest.mark.parametrize("statusword,position", [(0x0237, 0), (0xFFFF, -(1 << 31)), (0, (1 << 31) - 1)])
def test_tpdo1_round_trips(statusword, position):
    assert co.TPDO1.unpack(co.TPDO1.pack(statusword, position)) == (statusword, position)
    assert co.TPDO1.size == 6


@pytest.mark.parametrize("cw,torque", [(0x000F, 0), (0x0080, -32768), (0x0006, 32767)])
def test_rpdo1_round_trips(cw, torque):
    assert co.RPDO1.unpack(co.RPDO1.pack(cw, torque)) == (cw, torque)
    assert co.RPDO1.size == 4


def test_emcy_and_heartbeat_round_trip():
    code, reg, mfr = co.EMCY.unpack(co.pack_emcy(0x8130, 0x11, b"abcde"))
    assert (code, reg, mfr) == (0x8130, 0x11, b"abcde")
    assert co.HEARTBEAT.unpack(co.HEARTBEAT.pack(co.HB_OPERATIONAL)) == (co.HB_OPERATIONAL,)


@pytest.mark.parametrize("size,value", [(s, v) for s in (1, 2, 4) for v in (0, 1, -1, 0x7F, 0x1234, -32768)
                                        if -(1 << (8 * s - 1)) <= v < (1 << (8 * s))])
def test_expedited_sdo_carries_every_value_of_its_size(size, value):
    for payload in (co.pack_sdo_download(0x6071, 0, value, size), co.pack_sdo_upload_response(0x6071, 0, value, size)):
        cs, index, sub, data = co.SDO.unpack(payload)
        raw, n = co.sdo_data(cs, data)
        assert (index, sub, n) == (0x6071, 0, size)
        assert raw == value & ((1 << (8 * size)) - 1)


@pytest.mark.parametrize("state", list(State))
def test_statusword_of_a_state_decodes_to_that_state(state):
    assert co.state_of(co.statusword_of(state)) == state
    # bits outside the state bits (warning, remote, target reached, manufacturer) do not change the state
    assert co.state_of(co.statusword_of(state) | co.SW_WARNING | co.SW_TARGET_REACHED | 0xC000) == state


@pytest.mark.parametrize("start", [State.SWITCH_ON_DISABLED, State.READY_TO_SWITCH_ON, State.SWITCHED_ON,
                                   State.OPERATION_ENABLED, State.QUICK_STOP_ACTIVE, State.FAULT])
def test_the_host_reaches_operation_enabled_from_any_state_one_step_per_cycle(start):
    state, cw = start, 0
    for cycle in range(6):
        if state == State.OPERATION_ENABLED:
            break
        new_cw = co.host_controlword(state, True, cw, fault_reset=True)
        state, cw = co.device_transition(state, new_cw, cw), new_cw
    assert state == State.OPERATION_ENABLED
    assert cycle <= 5


@pytest.mark.parametrize("start", [State.OPERATION_ENABLED, State.SWITCHED_ON, State.READY_TO_SWITCH_ON])
def test_disabling_leaves_the_amplifier_off_in_one_step(start):
    cw = co.host_controlword(start, False, co.CW_ENABLE_OPERATION, fault_reset=False)
    assert co.device_transition(start, cw, co.CW_ENABLE_OPERATION) == State.READY_TO_SWITCH_ON


def test_fault_is_left_only_on_a_rising_edge_of_bit_7():
    for prev, cw in itertools.product((0x00, 0x80, 0x0F, 0x8F), repeat=2):
        after = co.device_transition(State.FAULT, cw, prev)
        rising = bool(cw & 0x80) and not prev & 0x80
        assert after == (State.SWITCH_ON_DISABLED if rising else State.FAULT)


def test_without_fault_reset_the_host_keeps_a_faulted_drive_disabled():
    state, cw = State.FAULT, 0
    for _ in range(5):
        cw_new = co.host_controlword(state, True, cw, fault_reset=False)
        state, cw = co.device_transition(state, cw_new, cw), cw_new
        assert state == State.FAULT and cw == co.CW_DISABLE_VOLTAGE


def test_cob_ids_and_a_bad_node_is_refused():
    assert co.cob_id(co.COB_TPDO1, 5) == 0x185
    with pytest.raises(ValueError, match="128.*1..127"):
        co.cob_id(co.COB_RPDO1, 128)


def test_nmt_and_sdo_abort_round_trip():
    assert co.NMT.unpack(co.NMT.pack(co.NMT_RESET_COMMUNICATION, 0)) == (co.NMT_RESET_COMMUNICATION, 0)
    cs, index, sub, data = co.SDO.unpack(co.pack_sdo_abort(0x6060, 0, co.SDO_ABORT_VALUE_RANGE))
    assert (cs, index, sub, int.from_bytes(data, "little")) == (co.SDO_ABORT, 0x6060, 0, co.SDO_ABORT_VALUE_RANGE)


def test_every_statusword_decodes_to_a_state_and_the_table_matches_the_bit_patterns():
    for sw in range(0x10000):
        state = co.state_of(sw)
        mask = 0x4F if state in (State.NOT_READY_TO_SWITCH_ON, State.SWITCH_ON_DISABLED, State.FAULT,
                                 State.FAULT_REACTION_ACTIVE) else 0x6F
        assert sw & mask == state.value or (state == State.NOT_READY_TO_SWITCH_ON and sw & 0x4F not in (0x40, 0x08, 0x0F))
