"""Fixture: write a small PDS3 DTM in the label layout of a real HiRISE product.

The keywords, their order, units and the attached-label layout follow the label of
DTEEC_048842_1985_048908_1985_U01 (Jezero crater); only sizes and values are ours.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

MISSING = float(np.frombuffer(bytes.fromhex("FF7FFFFB"), dtype=">f4")[0])

LABEL = """PDS_VERSION_ID               = PDS3

/* Simple Cylindrical/Equirectangular Projection of Mars, Jezero Crater */

/* Identification */
RECORD_TYPE                  = FIXED_LENGTH
RECORD_BYTES                 = {record_bytes}
FILE_RECORDS                 = {file_records}
LABEL_RECORDS                = {label_records}
^IMAGE                       = {image_record}
DATA_SET_ID                  = "MRO-M-HIRISE-5-DTM-V1.0"
PRODUCER_INSTITUTION_NAME    = "UNIVERSITY OF ARIZONA"
PRODUCER_ID                  = "UA"
PRODUCER_FULL_NAME           = "JASON WANG"
PRODUCT_ID                   = "{product_id}"
PRODUCT_VERSION_ID           = "1.0"
INSTRUMENT_HOST_NAME         = "MARS RECONNAISSANCE ORBITER"
INSTRUMENT_HOST_ID           = "MRO"
INSTRUMENT_NAME              = "HIGH RESOLUTION IMAGING SCIENCE EXPERIMENT"
INSTRUMENT_ID                = "HIRISE"
TARGET_NAME                  = MARS
SOURCE_PRODUCT_ID            = ("ESP_048842_1985_RED", "ESP_048908_1985_RED")
RATIONALE_DESC               = "Mars 2020 landing site"
SOFTWARE_NAME                = "SOCET Set 5.6.0"

OBJECT = IMAGE
  LINES                      = {lines}
  LINE_SAMPLES               = {samples}
  BANDS                      = 1
  OFFSET                     = 0.0
  SCALING_FACTOR             = 1.0
  SAMPLE_BITS                = 32
  SAMPLE_BIT_MASK            = 2#11111111111111111111111111111111#
  SAMPLE_TYPE                = {sample_type}
  MISSING_CONSTANT           = 16#FF7FFFFB#
  VALID_MINIMUM              = {vmin}
  VALID_MAXIMUM              = {vmax}
END_OBJECT = IMAGE

OBJECT = IMAGE_MAP_PROJECTION
  ^DATA_SET_MAP_PROJECTION     = "DSMAP.CAT"
  MAP_PROJECTION_TYPE          = "EQUIRECTANGULAR"
  PROJECTION_LATITUDE_TYPE     = PLANETOCENTRIC
  A_AXIS_RADIUS                = 3396.19 <KM>
  B_AXIS_RADIUS                = 3396.19 <KM>
  C_AXIS_RADIUS                = 3396.19 <KM>
  COORDINATE_SYSTEM_NAME       = PLANETOCENTRIC
  POSITIVE_LONGITUDE_DIRECTION = EAST
  KEYWORD_LATITUDE_TYPE        = PLANETOCENTRIC
  CENTER_LATITUDE              = 15.0 <DEG>
  CENTER_LONGITUDE             = 180.0 <DEG>
  LINE_FIRST_PIXEL             = 1
  LINE_LAST_PIXEL              = {lines}
  SAMPLE_FIRST_PIXEL           = 1
  SAMPLE_LAST_PIXEL            = {samples}
  MAP_PROJECTION_ROTATION      = 0.0 <DEG>
  MAP_RESOLUTION               = 59275.0 <PIX/DEG>
  MAP_SCALE                    = {map_scale} <METERS/PIXEL>
  MAXIMUM_LATITUDE             = 18.5 <DEG>
  MINIMUM_LATITUDE             = 18.4 <DEG>
  LINE_PROJECTION_OFFSET       = 1090000.5 <PIXEL>
  SAMPLE_PROJECTION_OFFSET     = -5960000.5 <PIXEL>
  EASTERNMOST_LONGITUDE        = 77.5 <DEG>
  WESTERNMOST_LONGITUDE        = 77.4 <DEG>
END_OBJECT = IMAGE_MAP_PROJECTION

END
"""


def write_hirise_dtm(
    path: Path,
    elevation_m: np.ndarray,
    map_scale_m: float = 1.0,
    sample_type: str = "PC_REAL",
    product_id: str = "DTEEC_048842_1985_048908_1985_U01",
) -> Path:
    """Write `elevation_m` (NaN = missing) as an attached-label PDS3 DTM."""
    lines, samples = elevation_m.shape
    record_bytes = samples * 4
    data = np.where(np.isfinite(elevation_m), elevation_m, MISSING).astype("<f4")
    valid = elevation_m[np.isfinite(elevation_m)]
    fields = dict(
        record_bytes=record_bytes,
        lines=lines,
        samples=samples,
        sample_type=sample_type,
        product_id=product_id,
        map_scale=f"{map_scale_m:.6f}",
        vmin=f"{valid.min():.4f}",
        vmax=f"{valid.max():.4f}",
    )
    label_records = 1
    while True:  # the label must fit in whole records
        text = LABEL.format(
            file_records=label_records + lines, label_records=label_records, image_record=label_records + 1, **fields
        ).replace("\n", "\r\n")
        if len(text) <= label_records * record_bytes:
            break
        label_records += 1
    header = text.encode("ascii").ljust(label_records * record_bytes, b" ")
    Path(path).write_bytes(header + data.tobytes())
    return Path(path)


@pytest.fixture
def hirise_dtm():
    """The writer, for tests that build their own DTM."""
    return write_hirise_dtm
