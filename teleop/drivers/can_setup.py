"""The non-real-time CAN path: opening a configured bus, and request/answer exchanges (SDO, JR3 commands).

Used by configure() and zero_jr3() only, never in the cycle: these functions wait (polling the bus, calling
`idle()` between polls so that an in-process simulator can be stepped meanwhile) and raise HardwareError
naming the device and what did not answer. No thread, no notifier: the caller's thread reads the bus.
"""

from __future__ import annotations

import time
from collections.abc import Callable

import can

from teleop.drivers import cia402_codec as co
from teleop.drivers.hardware_config import BusConfig
from teleop.errors import HardwareError

class SdoAbort(HardwareError):
    """A device refused an SDO transfer; `code` is the CiA 301 abort code."""

    def __init__(self, message: str, code: int):
        super().__init__(message)
        self.code = code


SETUP_TIMEOUT_S = 1.0
"""How long a device may take to answer one set-up request."""


def open_bus(bus: BusConfig) -> can.BusABC:
    """The python-can bus of a configured bus; HardwareError naming it when it cannot be opened."""
    try:
        return can.Bus(interface=bus.interface, channel=bus.channel, bitrate=bus.bitrate)
    except Exception as exc:  # python-can raises several types (CanError, OSError, ImportError of a backend)
        raise HardwareError(f"bus {bus.name!r} (interface {bus.interface!r}, channel {bus.channel!r}) cannot be "
                            f"opened: {exc}") from exc


def sleep_briefly() -> None:
    """The default idle(): yield the CPU for 0.2 ms."""
    time.sleep(0.0002)


def request(bus: can.BusABC, can_id: int, data: bytes, answer_id: int, what: str,
            idle: Callable[[], None] = sleep_briefly, timeout_s: float = SETUP_TIMEOUT_S,
            accept: Callable[[bytes], bool] = lambda payload: True) -> bytes:
    """Send one frame, then wait for the first frame `answer_id` whose payload `accept`s; its payload.

    Frames of other ids that arrive meanwhile are discarded (set-up runs before the cycle).
    """
    try:
        bus.send(can.Message(arbitration_id=can_id, data=data, is_extended_id=False))
    except can.CanError as exc:
        raise HardwareError(f"{what}: cannot send on {bus.channel_info}: {exc}") from exc
    deadline = time.monotonic() + timeout_s
    while True:
        msg = bus.recv(timeout=0)
        while msg is not None:
            if msg.arbitration_id == answer_id and not msg.is_error_frame and accept(bytes(msg.data)):
                return bytes(msg.data)
            msg = bus.recv(timeout=0)
        if time.monotonic() > deadline:
            raise HardwareError(f"{what}: no answer (id 0x{answer_id:03x}) within {timeout_s:g} s")
        idle()


def send(bus: can.BusABC, can_id: int, data: bytes, what: str) -> None:
    """Send one frame that has no answer (NMT); HardwareError when the bus refuses it."""
    try:
        bus.send(can.Message(arbitration_id=can_id, data=data, is_extended_id=False))
    except can.CanError as exc:
        raise HardwareError(f"{what}: cannot send on {bus.channel_info}: {exc}") from exc


def _sdo_answer(index: int, subindex: int) -> Callable[[bytes], bool]:
    def accept(payload: bytes) -> bool:
        return len(payload) == 8 and co.SDO.unpack(payload)[1:3] == (index, subindex)
    return accept


def sdo_download(bus: can.BusABC, node: int, index: int, subindex: int, value: int, size: int, device: str,
                 idle: Callable[[], None] = sleep_briefly) -> None:
    """Write an object of `size` bytes by an expedited SDO; HardwareError naming the object on abort or silence."""
    what = f"{device}: SDO write 0x{index:04x}:{subindex} = {value}"
    answer = request(bus, co.COB_SDO_REQUEST + node, co.pack_sdo_download(index, subindex, value, size),
                     co.COB_SDO_RESPONSE + node, what, idle, accept=_sdo_answer(index, subindex))
    cs = answer[0]
    if cs == co.SDO_ABORT:
        code = int.from_bytes(answer[4:8], "little")
        raise SdoAbort(f"{what}: refused by the drive (SDO abort 0x{code:08x})", code)
    if cs != co.SDO_DOWNLOAD_RESPONSE:
        raise HardwareError(f"{what}: unexpected answer 0x{cs:02x}")


def sdo_upload(bus: can.BusABC, node: int, index: int, subindex: int, device: str,
               idle: Callable[[], None] = sleep_briefly) -> int:
    """Read an object (unsigned value) by an expedited SDO; HardwareError on abort, silence or a segmented
    answer."""
    what = f"{device}: SDO read 0x{index:04x}:{subindex}"
    answer = request(bus, co.COB_SDO_REQUEST + node, co.pack_sdo_upload_request(index, subindex),
                     co.COB_SDO_RESPONSE + node, what, idle, accept=_sdo_answer(index, subindex))
    cs, _, _, data = co.SDO.unpack(answer)
    if cs == co.SDO_ABORT:
        code = int.from_bytes(data, "little")
        raise SdoAbort(f"{what}: refused by the drive (SDO abort 0x{code:08x})", code)
    if cs & 0xE2 != 0x42:
        raise HardwareError(f"{what}: not an expedited answer (0x{cs:02x})")
    return co.sdo_data(cs, data)[0]
