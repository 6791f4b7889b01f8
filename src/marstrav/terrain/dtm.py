"""Writing and reading terrain products: one folder per terrain.

    dtm.tif      float32 GeoTIFF, Mars equirectangular CRS, nodata set
    texture.png  RGB texture on the DTM grid (what the simulator paints)
    classes.png  terrain-unit index per cell (TERRAIN_UNITS in meta.json)
    rocks.csv    rocks kept as separate bodies: x_m, y_m, diameter_m, height_m
    meta.json    source, resolution, extent, georeference, statistics

The folder is written under a temporary name and renamed when complete.
"""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import cv2
import numpy as np
import rasterio
from rasterio.transform import from_origin

from marstrav.errors import InputError
from marstrav.terrain.product import ROCK_COLUMNS, TERRAIN_UNITS, TerrainProduct

MARS_RADIUS_M = 3396190.0
# Equirectangular (standard parallel 0) on the IAU Mars sphere, as HiRISE DTMs use.
MARS_EQC_CRS = f"+proj=eqc +lat_ts=0 +lat_0=0 +lon_0=0 +x_0=0 +y_0=0 +R={MARS_RADIUS_M:.0f} +units=m +no_defs"
# The HiRISE MISSING_CONSTANT 16#FF7FFFFB# as float32.
NODATA = float(np.frombuffer(bytes.fromhex("FF7FFFFB"), dtype=">f4")[0])


def centre_easting_northing_m(lon_deg: float, lat_deg: float) -> tuple[float, float]:
    """Projected eqc coordinates of a planetocentric longitude/latitude."""
    return MARS_RADIUS_M * np.radians(lon_deg), MARS_RADIUS_M * np.radians(lat_deg)


def write_dtm_geotiff(
    path: Path, elevation_m: np.ndarray, resolution_m: float, centre_en_m: tuple[float, float], crs: str = MARS_EQC_CRS
) -> None:
    """Float32 GeoTIFF in a Mars equirectangular CRS; NaN cells are written as NODATA."""
    rows, cols = elevation_m.shape
    west = centre_en_m[0] - cols / 2 * resolution_m
    north = centre_en_m[1] + rows / 2 * resolution_m
    data = np.where(np.isfinite(elevation_m), elevation_m, NODATA).astype(np.float32)
    profile = dict(
        driver="GTiff",
        width=cols,
        height=rows,
        count=1,
        dtype="float32",
        crs=crs,
        transform=from_origin(west, north, resolution_m, resolution_m),
        nodata=NODATA,
        compress="deflate",
        predictor=3,
        tiled=True,
        blockxsize=256,
        blockysize=256,
    )
    with rasterio.open(path, "w", **profile) as dst:
        dst.write(data, 1)


def read_dtm_geotiff(path: Path) -> tuple[np.ndarray, float]:
    """Elevation (NaN at nodata) and resolution in metres."""
    with rasterio.open(path) as src:
        data = src.read(1, masked=True)
        resolution_m = float(src.res[0])
    return np.ma.filled(data.astype(np.float32), np.nan), resolution_m


def write_terrain(product: TerrainProduct, out_dir: Path, statistics: dict | None = None) -> Path:
    """Write a product folder atomically; returns its final path."""
    out_dir = Path(out_dir)
    tmp = out_dir.with_name(f".{out_dir.name}.tmp")
    shutil.rmtree(tmp, ignore_errors=True)
    tmp.mkdir(parents=True)
    try:
        # real DTMs keep their own projection; generated ones are placed by lon/lat
        crs = product.meta.get("crs") or MARS_EQC_CRS
        centre = product.meta.get("centre_easting_northing_m") or centre_easting_northing_m(
            product.meta.get("centre_lon_deg", 0.0), product.meta.get("centre_lat_deg", 0.0)
        )
        write_dtm_geotiff(tmp / "dtm.tif", product.elevation_m, product.resolution_m, centre, crs)
        cv2.imwrite(str(tmp / "texture.png"), cv2.cvtColor(product.texture_rgb, cv2.COLOR_RGB2BGR))
        cv2.imwrite(str(tmp / "classes.png"), product.classes)
        np.savetxt(
            tmp / "rocks.csv",
            product.rocks.reshape(-1, 4),
            fmt="%.4f",
            delimiter=",",
            header=",".join(ROCK_COLUMNS),
            comments="",
        )
        width, height = product.extent_m
        meta = {
            "name": product.name,
            "resolution_m": product.resolution_m,
            "shape": list(product.shape),
            "extent_m": [width, height],
            "terrain_units": list(TERRAIN_UNITS),
            **product.meta,
            "crs": crs,
            "centre_easting_northing_m": [float(c) for c in centre],
        }
        if statistics is not None:
            meta["statistics"] = statistics
        (tmp / "meta.json").write_text(json.dumps(meta, indent=2, sort_keys=True) + "\n")
        shutil.rmtree(out_dir, ignore_errors=True)
        tmp.rename(out_dir)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    return out_dir


def read_terrain(folder: Path) -> TerrainProduct:
    """Read a product folder written by :func:`write_terrain`."""
    folder = Path(folder)
    for name in ("dtm.tif", "texture.png", "classes.png", "rocks.csv", "meta.json"):
        if not (folder / name).is_file():
            raise InputError(folder / name, "missing (run the terrain stage first)")
    try:
        elevation, resolution_m = read_dtm_geotiff(folder / "dtm.tif")
    except rasterio.errors.RasterioError as err:
        raise InputError(folder / "dtm.tif", f"unreadable GeoTIFF ({err})") from err
    texture_bgr = cv2.imread(str(folder / "texture.png"), cv2.IMREAD_COLOR)
    classes = cv2.imread(str(folder / "classes.png"), cv2.IMREAD_UNCHANGED)
    if texture_bgr is None or classes is None:
        raise InputError(folder, "texture.png or classes.png is not a readable PNG")
    if texture_bgr.shape[:2] != elevation.shape or classes.shape != elevation.shape:
        raise InputError(folder, f"texture/classes shape differs from dtm.tif {elevation.shape}")
    rock_lines = (folder / "rocks.csv").read_text().splitlines()[1:]
    rocks = (np.loadtxt(rock_lines, delimiter=",", ndmin=2) if rock_lines else np.zeros((0, 4))).reshape(-1, 4)
    meta = json.loads((folder / "meta.json").read_text())
    return TerrainProduct(
        meta["name"], elevation, resolution_m, cv2.cvtColor(texture_bgr, cv2.COLOR_BGR2RGB), classes, rocks, meta
    )
