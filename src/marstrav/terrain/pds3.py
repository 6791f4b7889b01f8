"""PDS3 images with an attached ODL label (HiRISE DTM `.IMG` files).

GDAL's PDS driver reads the pixels (through rasterio); we parse the label with `pvl`
first, to refuse what GDAL would misread: unknown sample types and truncated files.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from marstrav.errors import InputError

# SAMPLE_TYPE values GDAL's PDS driver decodes, by byte order.
KNOWN_SAMPLE_TYPES = {
    "PC_REAL": "<",
    "IEEE_REAL": ">",
    "REAL": ">",
    "FLOAT": ">",
    "LSB_INTEGER": "<",
    "MSB_INTEGER": ">",
    "INTEGER": ">",
    "LSB_UNSIGNED_INTEGER": "<",
    "MSB_UNSIGNED_INTEGER": ">",
    "UNSIGNED_INTEGER": ">",
}
_MAX_LABEL_BYTES = 1 << 20


@dataclass(frozen=True)
class Pds3ImageLabel:
    """What we need from the label of a single-band PDS3 image."""

    lines: int
    line_samples: int
    sample_type: str
    sample_bits: int
    record_bytes: int
    image_offset_bytes: int
    missing_constant: float | None
    map_scale_m: float | None
    projection: str | None

    @property
    def expected_size_bytes(self) -> int:
        return self.image_offset_bytes + self.lines * self.line_samples * self.sample_bits // 8


def _label_text(path: Path) -> str:
    with open(path, "rb") as handle:
        head = handle.read(_MAX_LABEL_BYTES)
    text = head.decode("latin-1")
    for marker in ("\r\nEND\r\n", "\nEND\n", "\nEND\r\n", "\r\nEND\n"):
        end = text.find(marker)
        if end >= 0:
            return text[: end + len(marker)]
    raise InputError(path, "no PDS3 label (no END line in the first MiB)")


def _missing_constant(value: object, sample_type: str) -> float | None:
    """MISSING_CONSTANT may be a number or a hex bit pattern such as 16#FF7FFFFB#."""
    if value is None:
        return None
    if isinstance(value, (int, float)) and not isinstance(value, bool):
        if isinstance(value, int) and "REAL" in sample_type and value > 0xFFFF:
            # pvl turns 16#FF7FFFFB# into an int: reinterpret the bits as float32
            return float(np.frombuffer(int(value).to_bytes(4, "big"), dtype=">f4")[0])
        return float(value)
    return None


def read_pds3_label(path: Path) -> Pds3ImageLabel:
    """Parse and check the attached label; raise InputError naming the cause."""
    import pvl

    path = Path(path)
    if not path.is_file():
        raise InputError(path, "file not found")
    try:
        label = pvl.loads(_label_text(path))
    except (pvl.exceptions.LexerError, ValueError) as err:
        raise InputError(path, f"unreadable PDS3 label ({err.__class__.__name__})") from None
    try:
        image = label["IMAGE"]
        record_bytes = int(label["RECORD_BYTES"])
        pointer = label["^IMAGE"]
        sample_type = str(image["SAMPLE_TYPE"]).strip()
        lines, samples = int(image["LINES"]), int(image["LINE_SAMPLES"])
        bits = int(image["SAMPLE_BITS"])
    except KeyError as err:
        raise InputError(path, f"PDS3 label lacks {err.args[0]}") from None
    if sample_type not in KNOWN_SAMPLE_TYPES:
        raise InputError(path, f"unknown SAMPLE_TYPE {sample_type!r} in the PDS3 label")
    if int(image.get("BANDS", 1)) != 1:
        raise InputError(path, "only single-band DTMs are supported")
    # ^IMAGE is a 1-based record number, or a (file, record) pair, or a byte count
    if isinstance(pointer, int):
        offset = (pointer - 1) * record_bytes
    elif hasattr(pointer, "units") and str(pointer.units).upper() == "BYTES":
        offset = int(pointer.value) - 1
    else:
        raise InputError(path, f"^IMAGE pointer {pointer!r} points outside this file (detached label)")
    projection = label.get("IMAGE_MAP_PROJECTION", {})
    scale = projection.get("MAP_SCALE")
    scale_m = None
    if scale is not None:
        value = float(getattr(scale, "value", scale))
        unit = str(getattr(scale, "units", "METERS/PIXEL")).upper()
        scale_m = value * 1000.0 if unit.startswith("KM") else value
    parsed = Pds3ImageLabel(
        lines,
        samples,
        sample_type,
        bits,
        record_bytes,
        offset,
        _missing_constant(image.get("MISSING_CONSTANT"), sample_type),
        scale_m,
        str(projection.get("MAP_PROJECTION_TYPE", "")) or None,
    )
    actual = path.stat().st_size
    if actual < parsed.expected_size_bytes:
        raise InputError(path, f"truncated: {actual} bytes, the label needs {parsed.expected_size_bytes}")
    return parsed
