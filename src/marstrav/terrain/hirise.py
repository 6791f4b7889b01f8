"""HiRISE DTMs: product IDs, the PDS archive fetch, and reading a PDS3 `.IMG`.

A DTM product ID such as ``DTEEC_048842_1985_048908_1985_U01`` names the two stereo
images (orbit, latitude code); the public archive keeps it at
``PDS/DTM/{PSP|ESP}/ORB_{first orbit's hundred}_{..99}/{IMG1}_{IMG2}/{ID}.IMG``,
where an image is PSP (Primary Science Phase) below orbit 11000 and ESP after.
"""

from __future__ import annotations

import hashlib
import logging
import re
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from marstrav.errors import InputError
from marstrav.terrain.pds3 import read_pds3_label

log = logging.getLogger(__name__)

PRODUCT_ID_RE = re.compile(r"^DT([ER])([EP])([A-Z])_(\d{6})_(\d{4})_(\d{6})_(\d{4})_([A-Z])(\d{2})$")
PSP_LAST_ORBIT = 10999
DEFAULT_ARCHIVE_URL = "https://www.uahirise.org"


@dataclass(frozen=True)
class DtmProductId:
    """A parsed HiRISE DTM product ID."""

    product_id: str
    orbit_1: int
    lat_1: str
    orbit_2: int
    lat_2: str

    @staticmethod
    def parse(product_id: str) -> DtmProductId:
        match = PRODUCT_ID_RE.match(product_id)
        if match is None:
            raise InputError(
                None, f"HiRISE product ID {product_id!r} is not of the form DTEEC_048842_1985_048908_1985_U01"
            )
        return DtmProductId(product_id, int(match.group(4)), match.group(5), int(match.group(6)), match.group(7))

    @staticmethod
    def phase(orbit: int) -> str:
        return "PSP" if orbit <= PSP_LAST_ORBIT else "ESP"

    def image_id(self, which: int) -> str:
        orbit, lat = (self.orbit_1, self.lat_1) if which == 1 else (self.orbit_2, self.lat_2)
        return f"{self.phase(orbit)}_{orbit:06d}_{lat}"

    def archive_path(self) -> str:
        """Path of the `.IMG` below the archive root."""
        hundred = self.orbit_1 // 100 * 100
        return (
            f"PDS/DTM/{self.phase(self.orbit_1)}/ORB_{hundred:06d}_{hundred + 99:06d}/"
            f"{self.image_id(1)}_{self.image_id(2)}/{self.product_id}.IMG"
        )

    def url(self, base_url: str = DEFAULT_ARCHIVE_URL) -> str:
        return f"{base_url.rstrip('/')}/{self.archive_path()}"


def sha256_of(path: Path, chunk_bytes: int = 1 << 20) -> str:
    digest = hashlib.sha256()
    with open(path, "rb") as handle:
        while chunk := handle.read(chunk_bytes):
            digest.update(chunk)
    return digest.hexdigest()


def _problem(path: Path, validate: Callable[[Path], None] | None) -> str | None:
    """What `validate` finds wrong with the file (its InputError's cause), or None."""
    if validate is None:
        return None
    try:
        validate(path)
    except InputError as err:
        return err.cause
    return None


def download(
    url: str,
    target: Path,
    sha256: str | None = None,
    timeout_s: float = 30.0,
    chunk_bytes: int = 1 << 20,
    validate: Callable[[Path], None] | None = None,
) -> Path:
    """Download `url` to `target` with resume, a progress bar and verification.

    Bytes go to ``target.part``; a rerun continues it with an HTTP Range request. The
    finished size must equal the server's total, the SHA-256 the given one (if any) and
    `validate` (raising InputError, e.g. the PDS3 label and its size) must pass; only then
    is the file renamed to `target`, so an error page or a cut file is never cached. A
    cached `target` is reused after the same checks; one that fails them is downloaded
    again.
    """
    import requests
    from tqdm import tqdm

    target = Path(target)
    if target.is_file():
        if sha256 is not None and sha256_of(target) != sha256:
            raise InputError(target, "cached file does not match the configured sha256; delete it")
        problem = _problem(target, validate)
        if problem is None:
            log.info("using cached %s", target)
            return target
        log.warning("%s: cached file is not a valid product (%s); downloading it again", target, problem)
        target.unlink()
    if url.startswith("http://"):
        log.warning("%s: plain HTTP, the download is not protected in transit; prefer https://", url)
    target.parent.mkdir(parents=True, exist_ok=True)
    part = target.with_name(target.name + ".part")
    have = part.stat().st_size if part.exists() else 0
    headers = {"Range": f"bytes={have}-"} if have else {}
    try:
        response = requests.get(url, headers=headers, stream=True, timeout=timeout_s)
    except requests.exceptions.RequestException as err:
        raise InputError(
            url,
            "cannot reach the HiRISE archive (offline?): download the file by "
            "hand and use terrain=hirise terrain.path=FILE "
            f"[{type(err).__name__}]",
        ) from None
    with response:
        if response.status_code == 416 and have:  # nothing left to fetch
            total = have
        elif response.status_code in (200, 206):
            if "text/html" in response.headers.get("Content-Type", ""):
                raise InputError(
                    url,
                    "the archive answered with an HTML page, not the product (moved, or an "
                    "error page?); nothing was cached",
                )
            if response.status_code == 200:
                have = 0  # server ignored the range: start over
            length = int(response.headers.get("Content-Length", 0))
            total = have + length if length else None
            mode = "ab" if have else "wb"
            with (
                open(part, mode) as out,
                tqdm(total=total, initial=have, unit="B", unit_scale=True, desc=target.name) as bar,
            ):
                for chunk in response.iter_content(chunk_bytes):
                    out.write(chunk)
                    bar.update(len(chunk))
        else:
            raise InputError(url, f"HTTP {response.status_code} from the archive")
    size = part.stat().st_size
    if total is not None and size != total:
        raise InputError(url, f"download stopped at {size} of {total} bytes; run again to resume")
    if sha256 is not None and sha256_of(part) != sha256:
        part.unlink()
        raise InputError(url, "sha256 of the download does not match the configured one")
    problem = _problem(part, validate)
    if problem is not None:
        part.unlink()
        raise InputError(url, f"the download is not a valid product ({problem}); nothing was cached")
    part.rename(target)
    return target


# --------------------------------------------------------------------------- sources


def _fill_small_holes(elevation_m: np.ndarray, resolution_m: float, max_hole_m2: float) -> np.ndarray:
    """Fill nodata regions up to `max_hole_m2` from the nearest valid cell."""
    from scipy import ndimage

    holes = ~np.isfinite(elevation_m)
    if not holes.any():
        return elevation_m
    labels, count = ndimage.label(holes)
    sizes_m2 = np.bincount(labels.ravel(), minlength=count + 1) * resolution_m**2
    small = holes & (sizes_m2[labels] <= max_hole_m2)
    _, (near_r, near_c) = ndimage.distance_transform_edt(holes, return_indices=True)
    filled = elevation_m.copy()
    filled[small] = elevation_m[near_r[small], near_c[small]]
    return filled


def _resample(native: np.ndarray, origin_px: tuple[int, int], factor: float, size_px: int) -> np.ndarray:
    """Cubic-spline resampling of `native` onto `size_px` x `size_px` cells, `factor`
    output cells per native cell, starting at native pixel `origin_px` (the margin
    around it keeps the spline exact at the crop's edges). Nodata stays nodata
    (nearest native cell); holes are bridged by nearest values for the spline only."""
    from scipy import ndimage

    centres = (np.arange(size_px) + 0.5) / factor - 0.5
    rows, cols = np.meshgrid(origin_px[0] + centres, origin_px[1] + centres, indexing="ij")
    valid = np.isfinite(native)
    bridged = native
    if not valid.all():
        _, (near_r, near_c) = ndimage.distance_transform_edt(~valid, return_indices=True)
        bridged = native[near_r, near_c]
    values = ndimage.map_coordinates(bridged.astype(np.float64), [rows, cols], order=3, mode="nearest")
    nearest_valid = valid[
        np.clip(np.rint(rows).astype(int), 0, native.shape[0] - 1),
        np.clip(np.rint(cols).astype(int), 0, native.shape[1] - 1),
    ]
    values[~nearest_valid] = np.nan
    return values


def _tint(gray: np.ndarray, regolith_rgb: list[int]) -> np.ndarray:
    """A single-band (HiRISE RED) orthoimage coloured with the regolith hue."""
    gray = gray.astype(np.float64)
    lo, hi = np.nanpercentile(gray, [1, 99])
    level = np.clip((gray - lo) / max(hi - lo, 1e-9), 0, 1) * 1.6  # regolith colour at ~mid-grey
    return np.clip(level[..., None] * np.asarray(regolith_rgb, dtype=np.float64), 0, 255).astype(np.uint8)


@dataclass
class HiriseTerrain:
    """A local HiRISE DTM (PDS3 `.IMG` with attached label, or any GDAL raster).

    Crop a window (centre offset from the DTM centre and size in metres), fill small
    nodata holes, refuse a mostly-nodata crop, resample to `resolution_m`, and paint
    it with the orthoimage at `texture_path` (JP2/GeoTIFF/PNG) or with terrain units.
    Optional `rocks` adds Golombek-Rapp rocks below the DTM's resolution.
    """

    name: str
    path: str | None
    seed: int = 0
    texture_path: str | None = None
    crop_centre_offset_m: tuple[float, float] = (0.0, 0.0)
    crop_size_m: float = 100.0
    resolution_m: float = 0.05
    max_hole_m2: float = 25.0
    max_nodata_fraction: float = 0.5
    elevation_range_m: tuple[float, float] = (-9000.0, 22000.0)  # Mars: -8.2 km to +21.2 km
    texture: object = None
    rocks: object = None
    roughness: object = None  # marstrav.terrain.roughness.UnitRoughness: micro-relief per unit

    def build(self):
        from marstrav.terrain.product import TerrainProduct

        if self.path is None:
            raise InputError(None, "terrain=hirise needs terrain.path=/path/to/DTEEC_...IMG")
        path = Path(self.path)
        native, margin_px, native_res_m, centre_en, crs = self._read_crop(path)
        top, left = margin_px
        crop_px = int(round(self.crop_size_m / native_res_m))
        crop = native[top : top + crop_px, left : left + crop_px]
        nodata_fraction = float(np.mean(~np.isfinite(crop)))
        if nodata_fraction > self.max_nodata_fraction:
            raise InputError(
                path,
                f"crop is mostly nodata ({nodata_fraction:.0%} > max_nodata_fraction {self.max_nodata_fraction:.0%})",
            )
        native = _fill_small_holes(native, native_res_m, self.max_hole_m2)
        size_px = int(round(self.crop_size_m / self.resolution_m))
        elevation = _resample(native, (top, left), native_res_m / self.resolution_m, size_px)
        rng = np.random.default_rng([self.seed, len(self.name)])
        rocks = np.zeros((0, 4))
        rock_mask = np.zeros(elevation.shape, dtype=bool)
        if self.rocks is not None:
            x_m = (np.arange(size_px) + 0.5 - size_px / 2) * self.resolution_m
            y_m = -x_m
            sampled = self.rocks.sample((self.crop_size_m, self.crop_size_m), rng)
            is_body = sampled[:, 2] >= self.rocks.body_diameter_min_m
            elevation, rock_mask = self.rocks.bake(elevation, sampled[~is_body], x_m, y_m)
            rocks = sampled[is_body]
        classes = self.texture.classify(elevation, self.resolution_m, rock_mask, rng)
        if self.roughness is not None:  # below the DTM's ~1 m resolution, like the rocks
            elevation = elevation + self.roughness.relief_m(classes, self.resolution_m, rng)
        if self.texture_path is not None:
            texture = self._read_texture(Path(self.texture_path), path, (size_px, size_px))
        else:
            texture = self.texture.colourise(classes, rng)
        meta = {
            "source": "hirise",
            "source_path": str(path),
            "native_resolution_m": native_res_m,
            "crs": crs,
            "centre_easting_northing_m": list(centre_en),
            "crop_size_m": self.crop_size_m,
            "crop_centre_offset_m": list(self.crop_centre_offset_m),
            "nodata_fraction_before_fill": nodata_fraction,
            "texture_source": str(self.texture_path) if self.texture_path else "terrain units",
            "rock_abundance_k": getattr(self.rocks, "abundance_k", None),
            "unit_roughness_rms_m": None if self.roughness is None else dict(self.roughness.rms_m),
        }
        return TerrainProduct(self.name, elevation.astype(np.float32), self.resolution_m, texture, classes, rocks, meta)

    def _crop_window(self, width_px: int, height_px: int, res_m: float, path: Path):
        from rasterio.windows import Window

        size_px = self.crop_size_m / res_m
        col0 = width_px / 2 + self.crop_centre_offset_m[0] / res_m - size_px / 2
        row0 = height_px / 2 - self.crop_centre_offset_m[1] / res_m - size_px / 2
        if col0 < 0 or row0 < 0 or col0 + size_px > width_px or row0 + size_px > height_px:
            raise InputError(
                path,
                f"crop of {self.crop_size_m} m at offset {list(self.crop_centre_offset_m)} m "
                f"leaves the DTM ({width_px * res_m:.0f} x {height_px * res_m:.0f} m)",
            )
        return Window(int(round(col0)), int(round(row0)), int(round(size_px)), int(round(size_px)))

    def _read_crop(self, path: Path, margin_px: int = 4):
        """The crop window plus up to `margin_px` native pixels around it."""
        import rasterio
        from rasterio.windows import Window

        label = read_pds3_label(path) if path.suffix.upper() == ".IMG" else None
        try:
            with rasterio.open(path) as src:
                res_m = float(label.map_scale_m) if label and label.map_scale_m else float(src.res[0])
                window = self._crop_window(src.width, src.height, res_m, path)
                top, left = min(margin_px, window.row_off), min(margin_px, window.col_off)
                bottom = min(margin_px, src.height - window.row_off - window.height)
                right = min(margin_px, src.width - window.col_off - window.width)
                padded = Window(
                    window.col_off - left,
                    window.row_off - top,
                    window.width + left + right,
                    window.height + top + bottom,
                )
                data = src.read(1, window=padded, masked=True).astype(np.float64)
                centre_en = src.window_transform(window) * (window.width / 2, window.height / 2)
                crs = src.crs.to_proj4() if src.crs else None
                nodata = src.nodata
        except rasterio.errors.RasterioError as err:
            raise InputError(path, f"GDAL cannot read it ({err})") from None
        values = np.ma.filled(data, np.nan)
        if label and label.missing_constant is not None:
            values[values == np.float32(label.missing_constant)] = np.nan
        elif nodata is not None:
            values[values == nodata] = np.nan
        values[np.abs(values) > 1e30] = np.nan  # any other sentinel near float32 max
        lo, hi = self.elevation_range_m
        with np.errstate(invalid="ignore"):
            implausible = (values < lo) | (values > hi)
        if implausible.any():
            log.warning(
                "%s: %d elevations outside the plausible %g to %g m (e.g. %.4g m) taken as nodata",
                path,
                int(implausible.sum()),
                lo,
                hi,
                float(values[implausible][0]),
            )
            values[implausible] = np.nan
        return values, (top, left), res_m, centre_en, crs

    def _read_texture(self, texture_path: Path, dtm_path: Path, out_shape: tuple[int, int]) -> np.ndarray:
        import rasterio

        if not texture_path.is_file():
            raise InputError(texture_path, "texture file not found")
        with rasterio.open(dtm_path) as dtm:
            dtm_res = float(dtm.res[0])
            window = self._crop_window(dtm.width, dtm.height, dtm_res, dtm_path)
            bounds = rasterio.windows.bounds(window, dtm.transform)
            dtm_shape = (dtm.height, dtm.width)
        try:
            with rasterio.open(texture_path) as src:
                if src.crs is not None and not src.transform.is_identity:
                    tex_window = rasterio.windows.from_bounds(*bounds, transform=src.transform)
                else:  # plain image covering the whole DTM
                    sy, sx = src.height / dtm_shape[0], src.width / dtm_shape[1]
                    tex_window = rasterio.windows.Window(
                        window.col_off * sx, window.row_off * sy, window.width * sx, window.height * sy
                    )
                bands = src.read(
                    window=tex_window, out_shape=(src.count, *out_shape), resampling=rasterio.enums.Resampling.bilinear
                )
        except rasterio.errors.RasterioError as err:
            raise InputError(texture_path, f"unreadable texture ({err})") from None
        if bands.shape[0] >= 3:
            return np.moveaxis(bands[:3], 0, -1).astype(np.uint8)
        return _tint(bands[0], self.texture.colours["regolith"])


@dataclass
class HiriseArchiveTerrain(HiriseTerrain):
    """A HiRISE DTM fetched from the PDS archive by product ID, cached locally."""

    product_id: str = ""
    base_url: str = DEFAULT_ARCHIVE_URL
    cache_dir: str = "data/cache/hirise"
    sha256: str | None = None

    def build(self):
        product = DtmProductId.parse(self.product_id)
        target = Path(self.cache_dir) / f"{product.product_id}.IMG"
        self.path = str(download(product.url(self.base_url), target, self.sha256, validate=read_pds3_label))
        return super().build()
