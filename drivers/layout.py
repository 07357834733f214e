"""Declarative frame layouts for the fixed-length binary IMU protocols, and their checksums.

No public interface document exists for the DMARS-I (DESIGN.md 3.1), so the frame is a table
here, not code: a real ICD drops in as one more preset. A layout says where the sync bytes, the
fields (numpy dtype, scale to SI), the counter and the checksum are; ``drivers.dmars.FrameCodec``
decodes any of them.

Presets (``PRESETS[name]``):

- ``dmars-19``: the 19-byte DMARS-I frame at 200 Hz, 115200 8N1 — sync 0x7E, uint32 ticks,
  status, six int16 (gyro then accel), XOR of bytes 0-17. The XOR is weak (one random frame
  in 256 passes), so frames are confirmed by their tick counter.
- ``kvh-format-a``: the KVH 1750-style "format A" — header FE 81 FF 55, six float32 (delta
  angle rad, acceleration g), status, 7-bit sequence, int16 temperature, CRC-32/MPEG-2 over
  bytes 0-31. The CRC is strong, so a single frame is trusted. The rate is a configuration
  of the real unit; the preset assumes 200 Hz (delta angles become rates at that rate).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from drivers.presets import IMU_PRESETS

GRAVITY_MPS2 = 9.80665
_DEG = np.pi / 180.0

#: The IMU fields every layout must carry, in this order in decoded blocks.
GYRO_FIELDS = ("gx", "gy", "gz")
ACCEL_FIELDS = ("ax", "ay", "az")


@dataclass(frozen=True, slots=True)
class Field:
    """One field: byte ``offset``, numpy ``dtype`` (e.g. ``'>i2'``), SI value = raw * ``scale``."""

    name: str
    offset: int
    dtype: str
    scale: float = 1.0


@dataclass(frozen=True, slots=True)
class FrameLayout:
    """A fixed-length frame.

    ``checksum`` is ``'xor8'`` (one byte at ``checksum_offset``, the XOR of the bytes before it)
    or ``'crc32-mpeg2'`` (big-endian uint32 at ``checksum_offset`` over the bytes before it).
    ``counter_modulus``: the counter field wraps there. With ``confirm_by_counter`` a frame is
    only accepted when its counter continues the previous frame's (by 1 to ``max_gap`` steps)
    or, without lock, when it starts a chain of ``lock_frames`` valid frames, each within
    ``lock_window`` bytes of the one before and continuing its counter by 1 to ``lock_gap``.
    ``valid_mask``/``valid_value``: ``status & mask == value`` means the device says the sample
    is good. ``baudrate`` is the serial default.
    """

    name: str
    sync: bytes
    length: int
    fields: tuple[Field, ...]
    checksum: str
    checksum_offset: int
    counter_modulus: int
    rate_hz: float
    valid_mask: int
    valid_value: int
    confirm_by_counter: bool
    baudrate: int
    max_gap: int = 200
    lock_window: int = 0
    lock_frames: int = 3
    lock_gap: int = 200

    def field(self, name: str) -> Field:
        for f in self.fields:
            if f.name == name:
                return f
        raise KeyError(f"layout {self.name} has no field {name!r}")

    def record_dtype(self) -> np.dtype:
        """A numpy structured dtype that views one frame (``length`` bytes)."""
        return np.dtype({
            "names": [f.name for f in self.fields],
            "formats": [f.dtype for f in self.fields],
            "offsets": [f.offset for f in self.fields],
            "itemsize": self.length,
        })


# ---------------------------------------------------------------------------------------------
# Checksums

def _crc32_mpeg2_table() -> NDArray[np.uint32]:
    table = np.zeros(256, dtype=np.uint32)
    for i in range(256):
        crc = i << 24
        for _ in range(8):
            crc = ((crc << 1) ^ 0x04C11DB7) if crc & 0x80000000 else (crc << 1)
            crc &= 0xFFFFFFFF
        table[i] = crc
    return table


_CRC_TABLE = _crc32_mpeg2_table()
_CRC_TABLE_LIST = [int(x) for x in _CRC_TABLE]


def crc32_mpeg2(data: bytes) -> int:
    """CRC-32/MPEG-2: poly 0x04C11DB7, init 0xFFFFFFFF, not reflected, no final XOR."""
    crc = 0xFFFFFFFF
    table = _CRC_TABLE_LIST
    for b in data:
        crc = ((crc << 8) & 0xFFFFFFFF) ^ table[(crc >> 24) ^ b]
    return crc


def crc32_mpeg2_rows(rows: NDArray[np.uint8]) -> NDArray[np.uint32]:
    """CRC-32/MPEG-2 of every row of a (m, k) byte array, one numpy pass per column."""
    crc = np.full(rows.shape[0], 0xFFFFFFFF, dtype=np.uint32)
    for j in range(rows.shape[1]):
        crc = (crc << np.uint32(8)) ^ _CRC_TABLE[(crc >> np.uint32(24)) ^ rows[:, j]]
    return crc


def xor8(data: bytes) -> int:
    acc = 0
    for b in data:
        acc ^= b
    return acc


def checksum_ok_rows(layout: FrameLayout, rows: NDArray[np.uint8]) -> NDArray[np.bool_]:
    """Whether each candidate frame (row of ``rows``, shape (m, length)) passes its checksum."""
    co = layout.checksum_offset
    if layout.checksum == "xor8":
        acc = rows[:, 0].copy()
        for j in range(1, co + 1):  # including the checksum byte: a good frame XORs to zero
            acc ^= rows[:, j]
        return acc == 0
    if layout.checksum == "crc32-mpeg2":
        got = rows[:, co:co + 4].astype(np.uint32)
        stored = (got[:, 0] << 24) | (got[:, 1] << 16) | (got[:, 2] << 8) | got[:, 3]
        return crc32_mpeg2_rows(rows[:, :co]) == stored
    raise ValueError(f"unknown checksum {layout.checksum!r}")


def checksum_bytes(layout: FrameLayout, body: bytes) -> bytes:
    """The checksum bytes that follow ``body`` (the first ``checksum_offset`` bytes)."""
    if layout.checksum == "xor8":
        return bytes([xor8(body)])
    if layout.checksum == "crc32-mpeg2":
        return crc32_mpeg2(body).to_bytes(4, "big")
    raise ValueError(f"unknown checksum {layout.checksum!r}")


# ---------------------------------------------------------------------------------------------
# Presets

DMARS_19 = FrameLayout(
    name="dmars-19",
    sync=b"\x7e",
    length=19,
    fields=(
        Field("counter", 1, ">u4"),
        Field("status", 5, "u1"),
        Field("gx", 6, ">i2", 90.0 / 2**15 * _DEG),
        Field("gy", 8, ">i2", 90.0 / 2**15 * _DEG),
        Field("gz", 10, ">i2", 90.0 / 2**15 * _DEG),
        Field("ax", 12, ">i2", 19.6 / 2**15),
        Field("ay", 14, ">i2", 19.6 / 2**15),
        Field("az", 16, ">i2", 19.6 / 2**15),
    ),
    checksum="xor8",
    checksum_offset=18,
    counter_modulus=2**32,
    rate_hz=200.0,
    valid_mask=0xC0,  # initialised and gyro enabled
    valid_value=0xC0,
    confirm_by_counter=True,
    baudrate=115200,
    max_gap=200,  # up to one second of lost frames still counts as a continuation
    lock_window=8 * 19,
)

KVH_FORMAT_A_RATE_HZ = 200.0

KVH_FORMAT_A = FrameLayout(
    name="kvh-format-a",
    sync=b"\xfe\x81\xff\x55",
    length=36,
    fields=(
        Field("gx", 4, ">f4", KVH_FORMAT_A_RATE_HZ),  # delta angle rad per sample -> rad/s
        Field("gy", 8, ">f4", KVH_FORMAT_A_RATE_HZ),
        Field("gz", 12, ">f4", KVH_FORMAT_A_RATE_HZ),
        Field("ax", 16, ">f4", GRAVITY_MPS2),
        Field("ay", 20, ">f4", GRAVITY_MPS2),
        Field("az", 24, ">f4", GRAVITY_MPS2),
        Field("status", 28, "u1"),
        Field("counter", 29, "u1"),
        Field("temperature", 30, ">i2", 1.0),
    ),
    checksum="crc32-mpeg2",
    checksum_offset=32,
    counter_modulus=128,
    rate_hz=KVH_FORMAT_A_RATE_HZ,
    valid_mask=0x77,
    valid_value=0x77,
    confirm_by_counter=False,
    baudrate=921600,
    max_gap=63,
)

#: The layout of each name in ``drivers.presets.IMU_PRESETS``.
PRESETS: dict[str, FrameLayout] = {layout.name: layout for layout in (DMARS_19, KVH_FORMAT_A)}


def get_layout(name: str) -> FrameLayout:
    """The preset called ``name``; a ValueError lists the known ones."""
    try:
        return PRESETS[name]
    except KeyError:
        raise ValueError(f"unknown IMU frame preset {name!r}; known: {list(IMU_PRESETS)}") from None
