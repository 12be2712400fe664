"""The link's packets: round trips of both kinds, every bad input refused by reason, the tag and its key file."""

import os
import struct

import numpy as np
import pytest

from link_helpers import KEY, OTHER_KEY, make_pair, random_command, random_feedback
from teleop.errors import ConfigError
from teleop.link.auth import Tagger, load_key
from teleop.link.packets import (
    COMMAND_SIZE,
    FEEDBACK_SIZE,
    HEADER,
    STAMP_OFFSET,
    TAG_BYTES,
    TYPE_COMMAND,
    TYPE_FEEDBACK,
)
from teleop.link.session import LinkSession

TAGS = pytest.mark.parametrize("key", [None, KEY], ids=["crc32", "hmac"])


@TAGS
def test_command_round_trip_keeps_every_field(key):
    master, slave = make_pair(key)
    rng = np.random.default_rng(1)
    for i in range(50):
        data, v = random_command(master, rng, t_ns=1_000_000 * i + 17)
        assert len(data) == COMMAND_SIZE
        packet = slave.receive(data, t_ns=1_000_000 * i + 500)
        c, h = packet.payload, packet.header
        assert (h.type, h.seq, h.sender_time_ns, h.state) == (TYPE_COMMAND, i + 1, 1_000_000 * i + 17, v["state"])
        assert np.array_equal(c.p_master_m, v["p"]) and np.array_equal(c.quat_master, v["q"])
        assert np.array_equal(c.twist_master, np.concatenate((v["v"], v["w"])))
        assert c.psi_rad == v["psi"] and c.engage == v["engage"]  # psi None stays None
        if v["head"] is None:
            assert c.quat_head is None
        else:
            assert np.array_equal(c.quat_head, v["head"])
        assert np.array_equal(c.energy_in_j, v["energy"])


@TAGS
def test_feedback_round_trip_keeps_every_field(key):
    master, slave = make_pair(key)
    rng = np.random.default_rng(2)
    for i in range(50):
        data, v = random_feedback(slave, rng, t_ns=10 * i + 3)
        assert len(data) == FEEDBACK_SIZE
        f = master.receive(data, t_ns=10 * i + 5).payload
        assert np.array_equal(f.wrench_n, v["wrench"]) and f.status == v["status"]
        assert np.array_equal(f.energy_in_j, v["energy"])
        for got, sent in ((f.p_tool_m, "p"), (f.quat_tool, "q"), (f.p_compliant_m, "pc"), (f.quat_compliant, "qc")):
            assert np.array_equal(got, v[sent])


def test_layout_is_fixed_little_endian_and_versioned():
    master, _ = make_pair(None)
    data, _ = random_command(master, np.random.default_rng(0), t_ns=0x0102030405060708)
    assert data[:2] == b"TL" and data[2] == 2 and data[3] == TYPE_COMMAND
    seq, echo, t_ns, age = struct.unpack_from("<IIQI", data, STAMP_OFFSET)
    assert (seq, echo, t_ns, age) == (1, 0, 0x0102030405060708, 0)
    assert HEADER.size == 32 and (COMMAND_SIZE, FEEDBACK_SIZE) == (248, 264)


def _resign(data: bytearray, key=None) -> bytes:
    Tagger(key).sign(data)
    return bytes(data)


def _bad_inputs():
    """(name, bytes, reason) for every kind of bad datagram, made from one valid command."""
    master, _ = make_pair(None)
    good, _ = random_command(master, np.random.default_rng(3), t_ns=5)
    cases = [("empty", b"", "short"), ("header only", good[:HEADER.size], "short"), ("truncated", good[:-1], "short"),
             ("extended", good + b"\0", "oversized"), ("magic", b"XX" + good[2:], "magic"),
             ("version 1", good[:2] + b"\x01" + good[3:], "version"), ("type", good[:3] + b"\x09" + good[4:], "type"),
             ("bad tag", good[:-1] + bytes([good[-1] ^ 1]), "tag"),
             ("payload flip", good[:40] + bytes([good[40] ^ 0x10]) + good[41:], "tag"),
             ("feedback where a command is due", None, "type")]
    b = bytearray(good)
    b[4] |= 0x80  # an unknown flag
    cases.append(("unknown flag", _resign(b), "malformed"))
    b = bytearray(good)
    struct.pack_into("<d", b, HEADER.size, float("nan"))
    cases.append(("nan position", _resign(b), "malformed"))
    b = bytearray(good)
    struct.pack_into("<d", b, HEADER.size + 24, 2.0)  # quaternion w: |q| != 1
    cases.append(("non-unit quaternion", _resign(b), "malformed"))
    b = bytearray(good)
    struct.pack_into("<d", b, HEADER.size + 8 * 14, 0.5)  # head quaternion w: |q| != 1
    cases.append(("non-unit head quaternion", _resign(b), "malformed"))
    b = bytearray(good)
    struct.pack_into("<d", b, HEADER.size + 8 * 20, -1e-3)  # an input energy below zero
    cases.append(("negative energy", _resign(b), "malformed"))
    b = bytearray(good)
    struct.pack_into("<d", b, HEADER.size + 8 * 23, float("inf"))
    cases.append(("infinite energy", _resign(b), "malformed"))
    b = bytearray(good)
    b[HEADER.size + 8 * 24] = 2  # engage byte
    cases.append(("engage 2", _resign(b), "malformed"))
    b = bytearray(good)
    struct.pack_into("<I", b, STAMP_OFFSET, 0)
    cases.append(("seq 0", _resign(b), "malformed"))
    b = bytearray(good)
    b[1 + HEADER.size - 4] = 1  # reserved word
    cases.append(("reserved set", _resign(b), "malformed"))
    b = bytearray(good)
    b[4] |= 0x01  # claims an HMAC, carries a CRC
    cases.append(("keyless claims hmac", _resign(b), "tag"))
    return cases


@pytest.mark.parametrize("name, data, reason", _bad_inputs(), ids=[c[0] for c in _bad_inputs()])
def test_every_bad_input_is_counted_by_reason_and_changes_nothing(name, data, reason):
    _, slave = make_pair(None)
    if data is None:
        other = LinkSession(TYPE_FEEDBACK, TYPE_COMMAND)
        data, _ = random_feedback(other, np.random.default_rng(4), t_ns=1)
    assert slave.receive(data, t_ns=10) is None
    rejected = slave.stats.rejected
    assert rejected[reason] == 1 and sum(rejected.values()) == 1
    assert slave.stats.accepted == 0 and slave.stats.newest_seq == 0 and slave.end_cycle() is False


@pytest.mark.parametrize("sender_key, receiver_key", [(OTHER_KEY, KEY), (None, KEY), (KEY, None)],
                         ids=["wrong key", "no key at a keyed side", "key at a keyless side"])
def test_a_peer_with_the_wrong_key_or_none_is_rejected(sender_key, receiver_key):
    master, _ = make_pair(sender_key)
    _, slave = make_pair(receiver_key)
    rng = np.random.default_rng(5)
    for i in range(20):
        assert slave.receive(random_command(master, rng, i)[0], i) is None
    assert slave.stats.rejected["tag"] == 20 and slave.stats.accepted == 0


def test_key_file_refused_unless_private(tmp_path):
    path = tmp_path / "link.key"
    path.write_bytes(KEY + b"\n")
    for mode in (0o644, 0o640, 0o604, 0o660, 0o700):
        os.chmod(path, mode)
        with pytest.raises(ConfigError, match=f"mode {mode:04o}.*0600 or stricter"):
            load_key(path)
    for mode in (0o600, 0o400):
        os.chmod(path, mode)
        assert load_key(path) == KEY  # the trailing newline is no part of the key


def test_key_file_errors_name_the_file_and_what_is_allowed(tmp_path):
    with pytest.raises(ConfigError, match="missing.key.*cannot read"):
        load_key(tmp_path / "missing.key")
    short = tmp_path / "short.key"
    short.write_bytes(b"abc")
    os.chmod(short, 0o600)
    with pytest.raises(ConfigError, match="3 bytes of key; allowed >= 16"):
        load_key(short)
    with pytest.raises(ConfigError, match="not a regular file"):
        load_key(tmp_path)


def test_tag_is_the_truncated_hmac_of_everything_before_it():
    import hashlib
    import hmac

    master, _ = make_pair(KEY)
    data, _ = random_command(master, np.random.default_rng(6), 1)
    assert data[-TAG_BYTES:] == hmac.new(KEY, data[:-TAG_BYTES], hashlib.sha256).digest()[:TAG_BYTES]
