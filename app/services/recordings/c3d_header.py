"""A C3D file's 512-byte header, read without ezc3d: how many bytes of data it declares (a file shorter than
that is truncated; ezc3d would read the frames that are there and say nothing) and its sampling rates.

Layout (C3D.org, "The C3D File Format User Guide", chapter 3): 16-bit words; word 1 the parameter section's
block and the key 0x50, 2 the 3D points, 3 the analog measurements per 3D frame (channels x samples), 4 and
5 the first and last frame, 7-8 the scale factor (negative: floating-point data), 9 the data's first block,
10 the analog samples per 3D frame, 11-12 the 3D frame rate. The parameter section's fourth byte names the
processor, which sets the byte order and the float format (83 + 1 Intel, 2 DEC, 3 MIPS)."""

from __future__ import annotations

import struct
from dataclasses import dataclass

from app.core.errors import InputError
from app.services.recordings.plausibility import number

BLOCK = 512
PROCESSORS = {84: "intel", 85: "dec", 86: "mips"}
RATE_TOLERANCE = 0.01


@dataclass(frozen=True)
class Header:
    points: int
    analog_per_frame: int
    first_frame: int
    last_frame: int
    scale: float
    data_start: int
    analog_samples_per_frame: int
    frame_rate: float

    @property
    def frames(self) -> int:
        return self.last_frame - self.first_frame + 1

    @property
    def data_bytes(self) -> int:
        """Bytes of 3D and analog data the header declares (4 values a point, 4 bytes a value if floating)."""
        size = 4 if self.scale < 0 else 2
        return self.frames * (4 * self.points + self.analog_per_frame) * size

    @property
    def analog_rate(self) -> float:
        return self.frame_rate * self.analog_samples_per_frame


def _float(raw: bytes, processor: str) -> float:
    if processor == "mips":
        return struct.unpack(">f", raw)[0]
    if processor == "dec":  # VAX F-float: the two 16-bit halves swapped, and 4 times the IEEE value
        return struct.unpack("<f", raw[2:4] + raw[0:2])[0] / 4.0
    return struct.unpack("<f", raw)[0]


def read_header(content: bytes) -> Header:
    """The header of a C3D file's bytes (InputError naming the file when it has none)."""
    if len(content) < BLOCK or content[1] != 0x50:
        raise InputError("file", "not a C3D file: no 512-byte header with the key 0x50")
    parameters = (content[0] - 1) * BLOCK
    if content[0] < 2 or parameters + 4 > len(content) or content[parameters + 3] not in PROCESSORS:
        raise InputError("file", "not a C3D file: its parameter section is missing or names no known processor")
    processor = PROCESSORS[content[parameters + 3]]
    order = ">" if processor == "mips" else "<"
    points, analogs, first, last = struct.unpack(order + "4H", content[2:10])
    data_start, samples = struct.unpack(order + "2H", content[16:20])
    scale, rate = _float(content[12:16], processor), _float(content[20:24], processor)
    return Header(points, analogs, first, last, scale, data_start, samples, rate)


def check_complete(content: bytes) -> Header:
    """The header, after checking that the file holds all the data it declares (InputError: truncated)."""
    header = read_header(content)
    if header.frames > 0 and header.data_start >= 1:
        expected = (header.data_start - 1) * BLOCK + header.data_bytes
        if len(content) < expected:
            raise InputError(
                "file",
                f"the C3D file is truncated: {len(content)} bytes, its header declares {header.frames} frames "
                f"in {expected} bytes",
                "a complete file",
            )
    return header


def check_rate(header: Header, rate_hz: float) -> None:
    """The analog rate ezc3d read (the ANALOG:RATE parameter) agrees with the header's frame rate times its
    analog samples per frame."""
    declared = header.analog_rate
    if declared > 0 and abs(rate_hz - declared) > RATE_TOLERANCE * declared:
        raise InputError(
            "file",
            f"inconsistent sampling rate: the analog data at {number(rate_hz)} Hz, the header "
            f"{number(header.frame_rate)} Hz x {header.analog_samples_per_frame} samples a frame",
            "one sampling rate",
        )
