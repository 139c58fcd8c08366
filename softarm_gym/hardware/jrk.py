"""The original Pololu jrk serial protocol (jrk 21v3 / 12v12; user's guide 0J38, Sec. 4), no I/O.

Command bytes have the MSB set, data bytes have it clear (7 bits of data each).

* Compact protocol: ``command, data...``; every jrk on the line obeys it.
* Pololu protocol: ``0xAA, device number, command & 0x7F, data...``; only
  the jrk with that device number obeys it (several jrks share one line).
* Optional CRC-7 (polynomial 0x91, bits taken least-significant first) is
  appended to every command the host sends when enabled on the jrk; a
  command with a bad CRC is ignored and sets the Serial CRC error bit.
  Replies carry no CRC.

Commands used here (0J38 Sec. 4.e-4.g):

==========================  =========================  ==============================
command                     compact bytes              reply
==========================  =========================  ==============================
Set Target (12 bit)         0xC0 + (t & 0x1F), t >> 5  none
Motor Off                   0xFF                       none
Get Target                  0xA3                       2 bytes, little endian
Get Feedback                0xA5                       2 bytes, little endian
Get Scaled Feedback         0xA7                       2 bytes, little endian
Get Error Flags Halting     0xB3                       2 bytes (bit i = error i); clears latched errors
Get Error Flags Occurred    0xB5                       2 bytes; errors since the last such command
==========================  =========================  ==============================

Documented examples (tested): Set Target 3229 is ``0xDD 0x64``; the CRC-7 of
``0x83 0x01`` is ``0x17``.
"""

from __future__ import annotations

import enum
from collections.abc import Iterator
from dataclasses import dataclass

__all__ = [
    "SET_TARGET",
    "MOTOR_OFF",
    "GET_TARGET",
    "GET_FEEDBACK",
    "GET_SCALED_FEEDBACK",
    "GET_ERROR_FLAGS_HALTING",
    "GET_ERROR_FLAGS_OCCURRED",
    "POLOLU_START",
    "REPLY_LENGTH",
    "ErrorFlags",
    "ProtocolError",
    "crc7",
    "encode",
    "set_target",
    "motor_off",
    "read_command",
    "decode_u16",
    "Command",
    "CommandParser",
]

SET_TARGET = 0xC0
MOTOR_OFF = 0xFF
GET_TARGET = 0xA3
GET_FEEDBACK = 0xA5
GET_SCALED_FEEDBACK = 0xA7
GET_ERROR_FLAGS_HALTING = 0xB3
GET_ERROR_FLAGS_OCCURRED = 0xB5
POLOLU_START = 0xAA
TARGET_MAX = 4095

READ_COMMANDS = (GET_TARGET, GET_FEEDBACK, GET_SCALED_FEEDBACK, GET_ERROR_FLAGS_HALTING, GET_ERROR_FLAGS_OCCURRED)
REPLY_LENGTH = dict.fromkeys(READ_COMMANDS, 2)
"""Bytes the jrk sends back for each read command."""


class ErrorFlags(enum.IntFlag):
    """The jrk's error bits (0J38 Sec. 4.f)."""

    AWAITING_COMMAND = 1 << 0
    NO_POWER = 1 << 1
    MOTOR_DRIVER = 1 << 2
    INPUT_INVALID = 1 << 3
    INPUT_DISCONNECT = 1 << 4
    FEEDBACK_DISCONNECT = 1 << 5
    MAX_CURRENT_EXCEEDED = 1 << 6
    SERIAL_SIGNAL = 1 << 7
    SERIAL_OVERRUN = 1 << 8
    SERIAL_RX_BUFFER_FULL = 1 << 9
    SERIAL_CRC = 1 << 10
    SERIAL_PROTOCOL = 1 << 11
    SERIAL_TIMEOUT = 1 << 12


class ProtocolError(ValueError):
    """Bytes that are not a valid jrk command or reply."""


def crc7(message: bytes) -> int:
    """CRC-7 of ``message`` as the jrk computes it (polynomial 0x91, LSB first)."""
    crc = 0
    for byte in message:
        crc ^= byte
        for _ in range(8):
            # the division of 0J38 Sec. 4.d on the bit-reversed stream: XOR, then shift
            crc = ((crc ^ 0x91) if crc & 1 else crc) >> 1
    return crc


def encode(command: int, data: bytes = b"", device: int | None = None, crc: bool = False) -> bytes:
    """Frame a command: compact protocol when ``device`` is None, else Pololu protocol."""
    if not 0x80 <= command <= 0xFF:
        raise ValueError(f"command byte must have its MSB set, got {command:#04x}")
    if any(b > 0x7F for b in data):
        raise ValueError("data bytes must have their MSB clear")
    if device is None:
        packet = bytes([command]) + bytes(data)
    else:
        if not 0 <= device <= 0x7F:
            raise ValueError(f"device number must be 0..127, got {device}")
        packet = bytes([POLOLU_START, device, command & 0x7F]) + bytes(data)
    return packet + bytes([crc7(packet)]) if crc else packet


def set_target(target: int, device: int | None = None, crc: bool = False) -> bytes:
    """Set Target High Resolution: ``0xC0 + (t & 0x1F), (t >> 5) & 0x7F`` (t in 0..4095)."""
    if not (isinstance(target, int) and 0 <= target <= TARGET_MAX):
        raise ValueError(f"jrk target must be an int in 0..{TARGET_MAX}, got {target!r}")
    return encode(SET_TARGET + (target & 0x1F), bytes([(target >> 5) & 0x7F]), device, crc)


def motor_off(device: int | None = None, crc: bool = False) -> bytes:
    """Motor Off (0xFF): the jrk stops driving until the next Set Target. Compact = every jrk."""
    return encode(MOTOR_OFF, b"", device, crc)


def read_command(command: int, device: int | None = None, crc: bool = False) -> bytes:
    """One of the read commands (a 2-byte reply follows)."""
    if command not in READ_COMMANDS:
        raise ValueError(f"not a read command: {command:#04x}")
    return encode(command, b"", device, crc)


def decode_u16(reply: bytes) -> int:
    """A 2-byte little-endian reply; anything else raises :class:`ProtocolError`."""
    if len(reply) != 2:
        raise ProtocolError(f"expected a 2-byte reply, got {len(reply)} byte(s): {bytes(reply).hex()}")
    return reply[0] | (reply[1] << 8)


@dataclass(frozen=True)
class Command:
    """A decoded command as a jrk sees it."""

    command: int
    """The full command byte (MSB set), e.g. 0xC0..0xDF for Set Target."""
    data: bytes
    device: int | None
    """Device number (Pololu protocol) or None (compact protocol: every jrk)."""

    @property
    def target(self) -> int | None:
        """The 12-bit target of a Set Target command."""
        if SET_TARGET <= self.command <= SET_TARGET + 0x1F and len(self.data) == 1:
            return (self.command & 0x1F) | (self.data[0] << 5)
        return None


def _data_length(command: int) -> int | None:
    if SET_TARGET <= command <= SET_TARGET + 0x1F:
        return 1
    if command == MOTOR_OFF or command in READ_COMMANDS:
        return 0
    return None  # unknown command


class CommandParser:
    """Incremental decoder of the byte stream a jrk receives (used by the rig emulator).

    ``feed(data)`` yields :class:`Command` objects and ``ProtocolError``
    instances (for the bytes it had to drop) in order; it never blocks and
    resynchronizes on the next command byte after garbage.
    """

    def __init__(self, crc: bool = False) -> None:
        self.crc = crc
        self._buf = bytearray()

    def feed(self, data: bytes) -> Iterator[Command | ProtocolError]:
        self._buf.extend(data)
        while self._buf:
            first = self._buf[0]
            if not first & 0x80:
                self._buf.pop(0)
                yield ProtocolError(f"data byte {first:#04x} where a command byte was expected")
                continue
            pololu = first == POLOLU_START
            header = 3 if pololu else 1
            if len(self._buf) < header:
                return
            if pololu:
                device, code = self._buf[1], self._buf[2] | 0x80
                if device & 0x80 or self._buf[2] & 0x80:
                    del self._buf[:1]
                    yield ProtocolError("malformed Pololu-protocol header")
                    continue
            else:
                device, code = None, first
            n_data = _data_length(code)
            if n_data is None:
                del self._buf[:header]
                yield ProtocolError(f"unknown command {code:#04x}")
                continue
            total = header + n_data + (1 if self.crc else 0)
            if len(self._buf) < total:
                return
            packet = bytes(self._buf[:total])
            body = packet[:-1] if self.crc else packet
            data = body[header:]
            if any(b & 0x80 for b in data):
                # a command byte inside the data: drop this packet, resync on that byte
                cut = header + next(i for i, b in enumerate(data) if b & 0x80)
                del self._buf[:cut]
                yield ProtocolError("command interrupted by a new command byte")
                continue
            if self.crc and packet[-1] & 0x80:
                # A CRC-7 is below 0x80: a byte with the MSB set in the CRC slot is the next
                # command, and the packet before it lost its CRC. Drop the packet, keep the command.
                del self._buf[: total - 1]
                yield ProtocolError(f"CRC missing after {body.hex()}: a command byte came instead")
                continue
            del self._buf[:total]
            if self.crc and packet[-1] != crc7(body):
                yield ProtocolError(f"CRC mismatch on {body.hex()}: got {packet[-1]:#04x}, want {crc7(body):#04x}")
                continue
            yield Command(code, data, device)
