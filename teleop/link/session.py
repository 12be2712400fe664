"""One side's half of the link protocol without a socket: stamping and signing what it sends, checking what
it receives (the codec, the tag, the sequence and replay window) and its statistics. The UDP endpoint and
the simulation's in-memory links both run it, so the simulated experiments exercise the same code.

Sequence rules, per received packet that passed the codec and the tag:
  seq newer than the newest           accepted (it becomes the newest; the seqs skipped are lost until they come)
  older, within the window, unseen    reordered: counted, dropped (a newer one is already in use)
  older, within the window, seen      duplicate: counted, dropped
  older than the window               rejected as 'replay', unless its sender time is later than the newest's:
                                      then the peer has restarted its sequence, which begins again there
With a key a replayed packet cannot pass for a restart (its sender time is the one it was signed with).
"""

from __future__ import annotations

from teleop.link.auth import Tagger
from teleop.link.packets import SIZES, Packet, decode, pack_command, pack_feedback, stamp_into
from teleop.link.stats import LinkStats

REPLAY_WINDOW = 64  # seqs behind the newest that are still told apart (reordered or duplicate)
_WINDOW_MASK = (1 << REPLAY_WINDOW) - 1
_SENT_TIMES = 1024  # the send times kept for matching echoes (1 s of packets at 1 kHz)


class LinkSession:
    """Send `tx_type` packets, receive `rx_type` ones. Not thread-safe; real-time safe."""

    def __init__(self, tx_type: int, rx_type: int, tagger: Tagger | None = None):
        self.tx_type, self.rx_type = tx_type, rx_type
        self.tagger = tagger or Tagger()
        self._sign = self.tagger.sign
        self.stats = LinkStats()
        self._buf = bytearray(SIZES[tx_type])
        self._sent_ns = [0] * _SENT_TIMES
        self.seq = 0  # of the last packet sent
        self._top = 0  # newest seq received (0: none)
        self._top_time_ns = 0
        self._seen = 0  # bit i: seq top - i received
        self._first = 0
        self._unique = 0
        self._arrival_ns = 0  # of the newest packet, for the echo
        self._received_this_cycle = False

    # --- sending: pack once the values are known, stamp and sign just before the send ----------------

    def pack_command(self, state: int, p_master_m, quat_master, v_master_m_s, omega_master_rad_s,
                     psi_rad: float | None, engage: bool, quat_head=None, energy_in_j=None) -> None:
        """The next command's payload (poses and twist in the master base frame, psi [rad] or None: the slave
        keeps its own; the operator's head orientation or None; the cumulative input energy (6,) [J] or None);
        send it with stamp()."""
        pack_command(self._buf, self.tagger.flags, state, p_master_m, quat_master, v_master_m_s, omega_master_rad_s,
                     psi_rad, engage, quat_head, energy_in_j)

    def pack_feedback(self, state: int, wrench_n, p_tool_m, quat_tool, p_compliant_m, quat_compliant,
                      status: int, energy_in_j=None) -> None:
        """The next feedback's payload (wrench in the master base frame, poses in the slave's, the cumulative
        input energy (6,) [J] or None); send it with stamp()."""
        pack_feedback(self._buf, self.tagger.flags, state, wrench_n, p_tool_m, quat_tool, p_compliant_m,
                      quat_compliant, status, energy_in_j)

    def stamp(self, t_ns: int) -> bytearray:
        """The packed packet with the next seq, the echo of the peer's newest and the send time t_ns [ns],
        signed: the buffer to send (reused by the next pack)."""
        seq = self.seq = self.seq + 1
        self._sent_ns[seq % _SENT_TIMES] = t_ns
        top = self._top
        age = t_ns - self._arrival_ns if top else 0
        buf = self._buf
        stamp_into(buf, seq, top, t_ns, age if age > 0 else 0)
        self._sign(buf)
        return buf

    def encode_command(self, t_ns: int, state: int, p_master_m, quat_master, v_master_m_s, omega_master_rad_s,
                       psi_rad: float | None, engage: bool, quat_head=None, energy_in_j=None) -> bytearray:
        """pack_command and stamp at t_ns in one call."""
        self.pack_command(state, p_master_m, quat_master, v_master_m_s, omega_master_rad_s, psi_rad, engage,
                          quat_head, energy_in_j)
        return self.stamp(t_ns)

    def encode_feedback(self, t_ns: int, state: int, wrench_n, p_tool_m, quat_tool, p_compliant_m, quat_compliant,
                        status: int, energy_in_j=None) -> bytearray:
        """pack_feedback and stamp at t_ns in one call."""
        self.pack_feedback(state, wrench_n, p_tool_m, quat_tool, p_compliant_m, quat_compliant, status, energy_in_j)
        return self.stamp(t_ns)

    # --- receiving ------------------------------------------------------------------------------------

    def receive(self, data: bytes, t_ns: int) -> Packet | None:
        """Check one datagram that arrived by t_ns [ns]: the packet if it is valid and the newest so far,
        else None with the reason counted. Never raises on any bytes."""
        stats = self.stats
        header, payload, reason = decode(data, self.rx_type, self.tagger)
        if header is None:
            stats.reject(reason)
            return None
        seq = header.seq
        if seq > self._top or self._top == 0:
            if self._top == 0:
                self._first, self._seen = seq, 1
            else:
                self._seen = ((self._seen << (seq - self._top)) | 1) & _WINDOW_MASK
            self._newest(seq, header.sender_time_ns, t_ns)
        else:
            behind = self._top - seq
            if behind >= REPLAY_WINDOW:
                if header.sender_time_ns <= self._top_time_ns:
                    stats.reject("replay")
                    return None
                stats.restart()  # a later sender time with a far lower seq: the peer began again
                self._first, self._seen = seq, 1
                self._unique = 0
                self._newest(seq, header.sender_time_ns, t_ns)
            elif self._seen >> behind & 1:
                stats.duplicate += 1
                return None
            else:
                self._seen |= 1 << behind
                self._unique += 1
                stats.reordered += 1
                stats.sequence(self._first, self._top, self._unique)
                return None
        echo = header.echo_seq
        if 0 < echo <= self.seq and self.seq - echo < _SENT_TIMES:
            stats.add_rtt(t_ns - self._sent_ns[echo % _SENT_TIMES] - header.echo_age_ns)
        return Packet(header, payload)

    def _newest(self, seq: int, sender_time_ns: int, t_ns: int) -> None:
        self._top, self._top_time_ns, self._arrival_ns = seq, sender_time_ns, t_ns
        self._unique += 1
        self._received_this_cycle = True
        self.stats.accepted += 1
        self.stats.sequence(self._first, self._top, self._unique)

    def end_cycle(self) -> bool:
        """Close the receiving half of a cycle (for the success rate); whether a new packet came in it."""
        got = self._received_this_cycle
        self._received_this_cycle = False
        self.stats.end_cycle(got)
        return got
