"""The packets' tag: a truncated HMAC-SHA256 with a pre-shared key, or a CRC-32 without one.

The HMAC makes a packet that was not made with the key (forged, altered, or from a peer with another key or
none) fail verification; with the replay window of the session it also refuses recorded packets sent again.
It does not encrypt: anyone on the network reads poses and wrenches. The CRC only catches corruption.
"""

from __future__ import annotations

import hmac
import os
import stat
import struct
import zlib
from pathlib import Path

from teleop.errors import ConfigError
from teleop.link.packets import FLAG_HMAC, TAG_BYTES

MIN_KEY_BYTES = 16
_ZERO_PAD = bytes(TAG_BYTES - 4)
_CRC = struct.Struct("<I12x")


def load_key(path: Path | str) -> bytes:
    """The key in `path` (its bytes, a trailing newline removed). Refused, with a ConfigError naming the file,
    unless it is a regular file that only its owner can read and write (mode 0600 or stricter) holding at
    least MIN_KEY_BYTES bytes."""
    path = Path(path)
    try:
        st = os.stat(path)
    except OSError as exc:
        raise ConfigError(f"link key_file = {str(path)!r}: cannot read it ({exc.strerror})") from None
    if not stat.S_ISREG(st.st_mode):
        raise ConfigError(f"link key_file = {str(path)!r}: not a regular file")
    mode = stat.S_IMODE(st.st_mode)
    if mode & 0o177:
        raise ConfigError(f"link key_file = {str(path)!r}: mode {mode:04o} lets others read or change the key; "
                          f"allowed 0600 or stricter (chmod 600 {path})")
    key = path.read_bytes().rstrip(b"\r\n")
    if len(key) < MIN_KEY_BYTES:
        raise ConfigError(f"link key_file = {str(path)!r}: {len(key)} bytes of key; allowed >= {MIN_KEY_BYTES} "
                          f"(e.g. head -c 32 /dev/urandom | base64 > {path})")
    return key


class Tagger:
    """Signs and verifies the last TAG_BYTES of a packet. Real-time safe (one digest per call)."""

    def __init__(self, key: bytes | None = None):
        if key is not None and len(key) < MIN_KEY_BYTES:
            raise ConfigError(f"link key: {len(key)} bytes; allowed >= {MIN_KEY_BYTES}")
        self._key = key
        # the key's inner and outer pads hashed once: each packet then costs a copy and its own bytes
        self._mac = hmac.new(key, digestmod="sha256") if key is not None else None
        self.flags = FLAG_HMAC if key is not None else 0

    @property
    def keyed(self) -> bool:
        return self._key is not None

    def sign(self, buf: bytearray) -> None:
        """Write the tag of buf[:-TAG_BYTES] into its last TAG_BYTES."""
        n = len(buf) - TAG_BYTES
        if self._key is None:
            _CRC.pack_into(buf, n, zlib.crc32(memoryview(buf)[:n]))
        else:
            mac = self._mac.copy()
            mac.update(memoryview(buf)[:n])
            buf[n:] = mac.digest()[:TAG_BYTES]

    def verify_unpacked(self, data: bytes, flags: int, crc: int, pad: bytes) -> bool:
        """Whether the packet's tag is the one this side would make, and of the same kind (a keyed side refuses
        CRC packets, a keyless one HMAC packets). crc, pad: the tag's first 4 bytes as an integer and the other
        12, from the packet's unpacking."""
        if (flags & FLAG_HMAC) != self.flags:
            return False
        n = len(data) - TAG_BYTES
        if self._key is None:
            return crc == zlib.crc32(memoryview(data)[:n]) and pad == _ZERO_PAD
        mac = self._mac.copy()
        mac.update(memoryview(data)[:n])
        return hmac.compare_digest(mac.digest()[:TAG_BYTES], data[n:])
