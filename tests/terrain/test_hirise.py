"""HiRISE DTMs: product IDs and URLs, the fetch, PDS3 reading, and bad inputs."""

import hashlib
import http.server
import subprocess
import sys
import threading

import numpy as np
import pytest
import rasterio
from hydra.utils import instantiate

from marstrav.config import REPO_ROOT, compose
from marstrav.errors import InputError
from marstrav.terrain.hirise import DtmProductId, download
from marstrav.terrain.pds3 import read_pds3_label

JEZERO = "DTEEC_048842_1985_048908_1985_U01"


def test_archive_url_of_an_esp_product():
    assert DtmProductId.parse(JEZERO).url("https://host") == (
        "https://host/PDS/DTM/ESP/ORB_048800_048899/ESP_048842_1985_ESP_048908_1985/"
        "DTEEC_048842_1985_048908_1985_U01.IMG"
    )


def test_archive_url_of_a_psp_product():
    assert DtmProductId.parse("DTEEC_002387_1985_003798_1985_A01").archive_path() == (
        "PDS/DTM/PSP/ORB_002300_002399/PSP_002387_1985_PSP_003798_1985/DTEEC_002387_1985_003798_1985_A01.IMG"
    )


@pytest.mark.parametrize(
    "bad", ["DTEEC_48842_1985_048908_1985_U01", "ESP_048842_1985_RED", "DTEEC_048842_1985_048908_1985", ""]
)
def test_product_id_of_the_wrong_form(bad):
    with pytest.raises(InputError, match="not of the form"):
        DtmProductId.parse(bad)


def _hirise(tmp_path, path, **overrides):
    extra = [f"terrain.{k}={v}" for k, v in overrides.items()]
    cfg = compose(
        [
            "terrain=hirise",
            f"terrain.path={path}",
            "world.extent_m=40",
            "world.resolution_m=0.25",
            f"paths.terrain={tmp_path}/terrain",
            *extra,
        ]
    )
    return instantiate(cfg.terrain, name="hirise")


def _ramp(lines=120, samples=100):
    rows, cols = np.mgrid[0:lines, 0:samples]
    return (-2500.0 + 0.5 * cols - 0.25 * rows).astype(np.float32)


def test_label_of_a_hirise_product(tmp_path, hirise_dtm):
    path = hirise_dtm(tmp_path / f"{JEZERO}.IMG", _ramp(), map_scale_m=1.0)
    label = read_pds3_label(path)
    assert (label.lines, label.line_samples, label.sample_type) == (120, 100, "PC_REAL")
    assert label.missing_constant == pytest.approx(-3.4028226550889045e38)
    assert label.map_scale_m == 1.0 and label.projection == "EQUIRECTANGULAR"


def test_pipeline_reads_a_pds3_dtm(tmp_path, hirise_dtm):
    """Acceptance 2: `python pipelines/terrain.py terrain=hirise terrain.path=FILE`."""
    elevation = _ramp()
    elevation[10:13, 40:43] = np.nan  # 9 m^2 hole: filled
    elevation[60:72, 44:56] = np.nan  # 144 m^2 hole: stays nodata
    path = hirise_dtm(tmp_path / f"{JEZERO}.IMG", elevation, map_scale_m=1.0)
    out = tmp_path / "terrain"
    result = subprocess.run(
        [
            sys.executable,
            str(REPO_ROOT / "pipelines/terrain.py"),
            "terrain=hirise",
            f"terrain.path={path}",
            "world.extent_m=40",
            "world.resolution_m=0.25",
            f"paths.terrain={out}",
            "terrain.roughness=null",  # the DTM's own heights, to check the crop and resampling
            f"paths.figures={tmp_path}/fig",
            f"paths.reports={tmp_path}/rep",
            f"tracking.uri=sqlite:///{tmp_path}/mlflow.db",
            f"tracking.artifact_root={tmp_path}/art",
        ],
        capture_output=True,
        text=True,
        cwd=tmp_path,
        timeout=300,
    )
    assert result.returncode == 0, result.stderr
    with rasterio.open(out / "hirise" / "dtm.tif") as dtm:
        assert dtm.res == (0.25, 0.25)
        assert dtm.crs.to_dict().get("proj") == "eqc"
        data = dtm.read(1, masked=True)
    assert data.shape == (160, 160)  # 40 m at 0.25 m
    # crop: 40 x 40 source pixels centred in the 100 x 120 DTM -> cols 30..69, rows 40..79
    # the big hole (rows 60..71, cols 44..55) sits at out rows 80..127, cols 56..103
    big = np.zeros((160, 160), dtype=bool)
    big[(60 - 40) * 4 : (72 - 40) * 4, (44 - 30) * 4 : (56 - 30) * 4] = True
    assert np.array_equal(data.mask, big)
    # elevation away from the hole edge: the ramp at each output cell's source position
    rows, cols = np.mgrid[0:160, 0:160]
    src_col, src_row = 30 + (cols + 0.5) / 4 - 0.5, 40 + (rows + 0.5) / 4 - 0.5
    expected = -2500.0 + 0.5 * src_col - 0.25 * src_row
    interior = np.zeros_like(big)
    interior[:40, :] = True  # rows 10+ source pixels above the hole (spline support)
    assert np.allclose(data.data[interior], expected[interior], atol=2e-3)
    assert (tmp_path / "fig" / "terrain_hirise.png").is_file()


def test_small_holes_are_filled_and_texture_is_read(tmp_path, hirise_dtm):
    elevation = _ramp()
    elevation[58:61, 48:51] = np.nan
    path = hirise_dtm(tmp_path / f"{JEZERO}.IMG", elevation)
    ortho = (np.arange(100 * 120) % 251).astype(np.uint8).reshape(120, 100)
    import cv2

    cv2.imwrite(str(tmp_path / "ortho.png"), ortho)
    product = _hirise(tmp_path, path, texture_path=tmp_path / "ortho.png").build()
    assert np.isfinite(product.elevation_m).all()
    assert product.texture_rgb.shape == (160, 160, 3) and product.texture_rgb.std() > 10


def test_an_impossible_elevation_spike_is_nodata_not_relief(tmp_path, hirise_dtm, caplog):
    # One 1e20 m cell (it gave "RMS slope 90 deg") in the crop's centre: taken as a hole
    # and filled from its neighbours, like any small nodata region.
    elevation = _ramp()
    elevation[60, 50] = 1e20
    product = _hirise(tmp_path, hirise_dtm(tmp_path / f"{JEZERO}.IMG", elevation)).build()
    clean = _hirise(tmp_path, hirise_dtm(tmp_path / "clean.IMG", _ramp())).build()
    assert "1 elevations outside the plausible -9000 to 22000 m (e.g. 1e+20 m) taken as nodata" in caplog.text
    assert np.isfinite(product.elevation_m).all()
    assert float(np.abs(product.elevation_m - clean.elevation_m).max()) < 1.0  # a ramp of 0.5 m per 1 m cell


def test_truncated_img(tmp_path, hirise_dtm):
    path = hirise_dtm(tmp_path / f"{JEZERO}.IMG", _ramp())
    path.write_bytes(path.read_bytes()[:-1000])
    with pytest.raises(InputError, match="truncated"):
        _hirise(tmp_path, path).build()


def test_unknown_sample_type(tmp_path, hirise_dtm):
    path = hirise_dtm(tmp_path / f"{JEZERO}.IMG", _ramp(), sample_type="VAX_REAL")
    with pytest.raises(InputError, match="unknown SAMPLE_TYPE 'VAX_REAL'"):
        _hirise(tmp_path, path).build()


def test_all_nodata_crop(tmp_path, hirise_dtm):
    elevation = _ramp()
    elevation[30:90, 20:80] = np.nan
    path = hirise_dtm(tmp_path / f"{JEZERO}.IMG", elevation)
    with pytest.raises(InputError, match="mostly nodata"):
        _hirise(tmp_path, path).build()


def test_missing_file(tmp_path):
    with pytest.raises(InputError, match="file not found"):
        _hirise(tmp_path, tmp_path / "nope.IMG").build()


def test_crop_outside_the_dtm(tmp_path, hirise_dtm):
    path = hirise_dtm(tmp_path / f"{JEZERO}.IMG", _ramp())
    with pytest.raises(InputError, match="leaves the DTM"):
        _hirise(tmp_path, path, crop_centre_offset_m="[40.0,0.0]").build()


def test_no_network_is_a_clear_error(tmp_path):
    cfg = compose(
        ["terrain=hirise_archive", "terrain.base_url=http://127.0.0.1:9", f"terrain.cache_dir={tmp_path}/cache"]
    )
    with pytest.raises(InputError, match="cannot reach the HiRISE archive"):
        instantiate(cfg.terrain, name="jezero").build()
    assert not list((tmp_path / "cache").glob("*.IMG"))


def test_bad_input_exits_with_one_line_and_leaves_nothing(tmp_path, hirise_dtm):
    path = hirise_dtm(tmp_path / f"{JEZERO}.IMG", _ramp(), sample_type="VAX_REAL")
    out = tmp_path / "terrain"
    result = subprocess.run(
        [
            sys.executable,
            str(REPO_ROOT / "pipelines/terrain.py"),
            "terrain=hirise",
            f"terrain.path={path}",
            f"paths.terrain={out}",
            f"tracking.uri=sqlite:///{tmp_path}/mlflow.db",
            f"tracking.artifact_root={tmp_path}/art",
        ],
        capture_output=True,
        text=True,
        cwd=tmp_path,
        timeout=300,
    )
    assert result.returncode == 2
    lines = [line for line in result.stderr.splitlines() if line.strip()]
    assert lines[-1] == f"error: {path}: unknown SAMPLE_TYPE 'VAX_REAL' in the PDS3 label"
    assert "Traceback" not in result.stderr
    assert not out.exists() or not any(out.iterdir())


class _RangeHandler(http.server.BaseHTTPRequestHandler):
    payload = b""
    content_type = "application/octet-stream"
    send_length = True  # False: no Content-Length, the body ends when the connection closes

    def do_GET(self):  # noqa: N802 (http.server's name)
        start = 0
        if "Range" in self.headers:
            start = int(self.headers["Range"].split("=")[1].split("-")[0])
        body = self.payload[start:]
        self.send_response(206 if start else 200)
        self.send_header("Content-Type", self.content_type)
        if self.send_length:
            self.send_header("Content-Length", str(len(body)))
        else:
            self.close_connection = True
        self.end_headers()
        self.wfile.write(body)

    def log_message(self, *args):
        pass


@pytest.fixture
def archive_server():
    server = http.server.ThreadingHTTPServer(("127.0.0.1", 0), _RangeHandler)
    thread = threading.Thread(target=server.serve_forever, daemon=True)
    thread.start()
    yield server
    server.shutdown()
    _RangeHandler.content_type, _RangeHandler.send_length = "application/octet-stream", True


def _product(tmp_path, hirise_dtm) -> bytes:
    (tmp_path / "made").mkdir(exist_ok=True)
    return hirise_dtm(tmp_path / "made" / f"{JEZERO}.IMG", _ramp()).read_bytes()


def test_a_valid_product_passes_the_label_check_and_is_cached(tmp_path, archive_server, hirise_dtm):
    _RangeHandler.payload = _product(tmp_path, hirise_dtm)
    url = f"http://127.0.0.1:{archive_server.server_port}/{JEZERO}.IMG"
    target = tmp_path / "cache" / f"{JEZERO}.IMG"
    assert download(url, target, validate=read_pds3_label).read_bytes() == _RangeHandler.payload


@pytest.mark.parametrize(
    ("served", "cause"),
    [
        (
            "html",
            "the archive answered with an HTML page, not the product (moved, or an error page?); nothing was cached",
        ),
        (
            "html_as_binary",
            "the download is not a valid product (no PDS3 label (no END line in the first MiB)); nothing was cached",
        ),
        ("cut_without_length", "the download is not a valid product (truncated: "),
    ],
)
def test_an_error_page_or_a_cut_file_is_never_cached(tmp_path, archive_server, hirise_dtm, served, cause):
    product = _product(tmp_path, hirise_dtm)
    if served == "html":
        _RangeHandler.payload, _RangeHandler.content_type = b"<html><body>Not here</body></html>", "text/html"
    elif served == "html_as_binary":
        _RangeHandler.payload = b"<html><body>Not here</body></html>"
    else:
        _RangeHandler.payload, _RangeHandler.send_length = product[: len(product) * 2 // 3], False
    url = f"http://127.0.0.1:{archive_server.server_port}/{JEZERO}.IMG"
    cache = tmp_path / "cache"
    for _ in range(2):  # the rerun meets the same fault, not "using cached"
        with pytest.raises(InputError) as error:
            download(url, cache / f"{JEZERO}.IMG", validate=read_pds3_label)
        assert str(error.value).startswith(f"{url}: {cause}")
        assert not cache.exists() or not list(cache.iterdir())


def test_a_bad_file_already_in_the_cache_is_downloaded_again(tmp_path, archive_server, hirise_dtm, caplog):
    _RangeHandler.payload = _product(tmp_path, hirise_dtm)
    target = tmp_path / "cache" / f"{JEZERO}.IMG"
    target.parent.mkdir()
    target.write_bytes(b"<html>an error page an earlier version cached</html>")
    url = f"http://127.0.0.1:{archive_server.server_port}/{JEZERO}.IMG"
    assert download(url, target, validate=read_pds3_label).read_bytes() == _RangeHandler.payload
    assert "cached file is not a valid product (no PDS3 label" in caplog.text
    assert "plain HTTP" in caplog.text


def test_download_resumes_and_verifies(tmp_path, archive_server):
    payload = np.random.default_rng(0).bytes(300_000)
    _RangeHandler.payload = payload
    url = f"http://127.0.0.1:{archive_server.server_port}/x.IMG"
    target = tmp_path / "x.IMG"
    (tmp_path / "x.IMG.part").write_bytes(payload[:123_456])  # an interrupted earlier run
    digest = hashlib.sha256(payload).hexdigest()
    assert download(url, target, sha256=digest).read_bytes() == payload
    assert not (tmp_path / "x.IMG.part").exists()
    assert download(url, target, sha256=digest) == target  # cached


def test_download_with_a_wrong_checksum_keeps_nothing(tmp_path, archive_server):
    _RangeHandler.payload = b"abc" * 1000
    url = f"http://127.0.0.1:{archive_server.server_port}/y.IMG"
    with pytest.raises(InputError, match="sha256"):
        download(url, tmp_path / "y.IMG", sha256="0" * 64)
    assert not list(tmp_path.iterdir())
