"""The plant server's wire format: one fixed little-endian struct per UDP datagram (docs/experiments.md).

Every datagram between a plant (``sosmc-gym plant-server``, or a rig driver that takes its place) and the
experiment runner (``sosmc-gym run-experiment --plant udp://HOST:PORT``) is one :data:`STRUCT` of
:data:`SIZE` bytes: a magic number and a version (anything else is refused), the message kind, a sequence
number, the sender's timestamp, the echo of the other side's last message (its round trip), the command and
the measurement. Unused fields are zero.

============  ===========================================================================================
kind          meaning
============  ===========================================================================================
``HELLO``     runner -> plant: start a session; ``seq`` = samples requested (0: the plant's horizon),
              ``Ts`` and ``context_id`` the runner's; repeated until measurement 0 arrives
``MEASURE``   plant -> runner: the measurement of sample ``seq`` (``y``), the command applied over the
              step before it (``u``), the echo of the last command received, the ZOH count, ``flags``
``COMMAND``   runner -> plant: the command ``u`` [N, N m] for sample ``seq`` (the measurement it answers)
``BYE``       either way: the session ends (the runner stops, or the plant stops or reached its horizon)
============  ===========================================================================================

This module imports only the standard library and :mod:`sosmc_gym.errors`, so a rig driver written in
Python can use it without the rest of the package.

>>> m = Message(kind=COMMAND, seq=7, t_sent=1.5, u=(10.0, -2.0))
>>> unpack(pack(m)) == m
True
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
import struct
from dataclasses import dataclass
from typing import Any

from ..errors import SosmcError

#: The first four bytes of every datagram.
MAGIC = b"SGRT"
#: Version of the layout; a datagram of another version is refused.
VERSION = 1

#: Message kinds.
HELLO, MEASURE, COMMAND, BYE = 1, 2, 3, 4
KINDS = {HELLO: "HELLO", MEASURE: "MEASURE", COMMAND: "COMMAND", BYE: "BYE"}

#: ``flags`` bits of a measurement.
FLAG_HELD = 1  #: the step before this sample ran on the held command (its command was missing or late: ZOH)
FLAG_END = 2  #: the last sample of the session (horizon reached, diverged, or the plant stops)
FLAG_DIVERGED = 4  #: the plant diverged at this sample (SPEC section 5)

#: The layout: little-endian, no padding.
STRUCT = struct.Struct("<4sHHIIdddII2d4ddQ")
#: Bytes per datagram.
SIZE = STRUCT.size

#: (field, struct code, unit, meaning), in wire order: the table of docs/experiments.md.
FIELDS: tuple[tuple[str, str, str, str], ...] = (
    ("magic", "4s", "-", "b'SGRT'"),
    ("version", "uint16", "-", "layout version, 1"),
    ("kind", "uint16", "-", "1 HELLO, 2 MEASURE, 3 COMMAND, 4 BYE"),
    ("seq", "uint32", "samples", "MEASURE: sample k; COMMAND: the k it answers; HELLO: samples requested"),
    ("flags", "uint32", "-", "MEASURE: bit 0 held (ZOH), bit 1 end, bit 2 diverged"),
    ("t_sent", "float64", "s", "sender's monotonic clock when sent"),
    ("echo_time", "float64", "s", "the t_sent of the other side's last message (COMMAND: of the measurement "
                                  "it answers; MEASURE: of the last command received)"),
    ("echo_hold", "float64", "s", "MEASURE: plant time from receiving that command to sending this"),
    ("echo_seq", "uint32", "samples", "MEASURE: seq of the last command received"),
    ("n_held", "uint32", "steps", "MEASURE: steps of this session run on a held command so far"),
    ("u", "2 x float64", "N, N m", "COMMAND: force, torque; MEASURE: the command applied over the step before"),
    ("y", "4 x float64", "m, rad, m/s, rad/s", "MEASURE: measured r, phi, r_dot, phi_dot"),
    ("Ts", "float64", "s", "sample time (HELLO: the runner's; MEASURE: the plant's)"),
    ("context_id", "uint64", "-", "the task without its horizon: 8 bytes of its SHA-256 (0: unknown, not checked)"),
)


class ProtocolError(SosmcError):
    """A datagram that is not a message of this layout (size, magic, version or kind)."""


@dataclass(frozen=True)
class Message:
    """One datagram's content (:data:`FIELDS`); :func:`pack` and :func:`unpack` convert it."""

    kind: int
    seq: int = 0
    flags: int = 0
    t_sent: float = 0.0
    echo_time: float = 0.0
    echo_hold: float = 0.0
    echo_seq: int = 0
    n_held: int = 0
    u: tuple[float, float] = (0.0, 0.0)
    y: tuple[float, float, float, float] = (0.0, 0.0, 0.0, 0.0)
    Ts: float = 0.0
    context_id: int = 0

    def replace(self, **changes: Any) -> Message:
        """A copy with ``changes``."""
        return dataclasses.replace(self, **changes)


def _uint(name: str, value: int, bits: int) -> int:
    if isinstance(value, bool) or not isinstance(value, int) or not 0 <= value < 2**bits:
        raise ProtocolError(f"{name} must be an integer in 0 .. {2**bits - 1}, got {value!r}")
    return value


def pack(msg: Message) -> bytes:
    """The :data:`SIZE` bytes of ``msg``.

    Raises
    ------
    ProtocolError
        An unknown kind or an integer field out of its range.
    """
    if msg.kind not in KINDS:
        raise ProtocolError(f"unknown message kind {msg.kind!r}; known: {KINDS}")
    u, y = tuple(msg.u), tuple(msg.y)
    if len(u) != 2 or len(y) != 4:
        raise ProtocolError(f"u has 2 and y 4 entries, got {len(u)} and {len(y)}")
    return STRUCT.pack(MAGIC, VERSION, msg.kind, _uint("seq", msg.seq, 32), _uint("flags", msg.flags, 32),
                       float(msg.t_sent), float(msg.echo_time), float(msg.echo_hold),
                       _uint("echo_seq", msg.echo_seq, 32), _uint("n_held", msg.n_held, 32), *map(float, u),
                       *map(float, y), float(msg.Ts), _uint("context_id", msg.context_id, 64))  # fmt: skip


def unpack(data: bytes) -> Message:
    """The message in the datagram ``data``.

    Raises
    ------
    ProtocolError
        ``data`` is not :data:`SIZE` bytes, or its magic, version or kind is not this layout's.
    """
    if len(data) != SIZE:
        raise ProtocolError(f"a message is {SIZE} bytes, got {len(data)}")
    f = STRUCT.unpack(data)
    if f[0] != MAGIC:
        raise ProtocolError(f"bad magic {f[0]!r} (expected {MAGIC!r}): not a sosmc-gym plant message")
    if f[1] != VERSION:
        raise ProtocolError(f"protocol version {f[1]}, this side speaks version {VERSION}")
    if f[2] not in KINDS:
        raise ProtocolError(f"unknown message kind {f[2]}; known: {KINDS}")
    return Message(kind=f[2], seq=f[3], flags=f[4], t_sent=f[5], echo_time=f[6], echo_hold=f[7], echo_seq=f[8],
                   n_held=f[9], u=(f[10], f[11]), y=(f[12], f[13], f[14], f[15]), Ts=f[16], context_id=f[17])


def context_id(context: Any) -> int:
    """The task's id on the wire: the first 8 bytes of the SHA-256 of ``context.to_dict()`` as sorted JSON, without
    its horizon ``n_revolutions`` (a session's HELLO sets that); never 0."""
    features = {k: v for k, v in context.to_dict().items() if k != "n_revolutions"}
    digest = hashlib.sha256(json.dumps(features, sort_keys=True).encode("utf-8")).digest()
    return int.from_bytes(digest[:8], "little") or 1


def finite(values: tuple[float, ...]) -> bool:
    """True if every value is a finite float (a command or a measurement to use)."""
    return all(math.isfinite(v) for v in values)


__all__ = [
    "BYE",
    "COMMAND",
    "FIELDS",
    "FLAG_DIVERGED",
    "FLAG_END",
    "FLAG_HELD",
    "HELLO",
    "KINDS",
    "MAGIC",
    "MEASURE",
    "SIZE",
    "STRUCT",
    "VERSION",
    "Message",
    "ProtocolError",
    "context_id",
    "finite",
    "pack",
    "unpack",
]
