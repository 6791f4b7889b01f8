"""TC normalisation: percentile min-max fitted on training cells, stored, reused."""

import json
from pathlib import Path

import numpy as np
import pytest
import yaml

from marstrav.labels.normalize import TCNormalizer

CONF = Path(__file__).resolve().parents[2] / "conf" / "labels" / "default.yaml"


def test_fit_percentiles_by_hand():
    # 0, 1, ..., 100: with linear interpolation the 1st percentile is 1, the 99th is 99.
    norm = TCNormalizer.fit(np.arange(101.0), (1.0, 99.0))
    assert (norm.lo, norm.hi, norm.percentiles, norm.n_train_cells) == (1.0, 99.0, (1.0, 99.0), 101)
    # (1 - 1) / 98 = 0; (50 - 1) / 98 = 0.5; (99 - 1) / 98 = 1; below/above clip to 0/1.
    np.testing.assert_allclose(norm.apply([1.0, 50.0, 99.0, -5.0, 200.0]), [0.0, 0.5, 1.0, 0.0, 1.0])
    assert np.isnan(norm.apply([np.nan])[0])


def test_outliers_do_not_set_the_scale():
    # 998 cells evenly over 10..20 plus one cell each at 0 and 1e4 (0.1 % each): the
    # 1st/99th percentiles sit at sorted positions 9.99 and 989.01, inside the even cells,
    # i.e. near 10 + 10 * 9 / 997 = 10.09 and 10 + 10 * 988 / 997 = 19.91.
    train = np.concatenate([[0.0], np.linspace(10.0, 20.0, 998), [1e4]])
    norm = TCNormalizer.fit(train)
    assert norm.lo == pytest.approx(10.09, abs=0.01) and norm.hi == pytest.approx(19.91, abs=0.01)
    assert norm.apply([1e4])[0] == 1.0


def test_fitted_on_training_only_and_reused_unchanged(tmp_path):
    rng = np.random.default_rng(0)
    train, test = rng.gamma(2.0, 3.0, 5000), rng.gamma(2.0, 5.0, 800)
    norm = TCNormalizer.fit(train)
    path = tmp_path / "sub" / "tc_normalizer.json"
    norm.save(path)
    loaded = TCNormalizer.load(path)
    assert loaded == norm
    # The test route is scaled with the training bounds, not its own.
    np.testing.assert_array_equal(loaded.apply(test), np.clip((test - norm.lo) / (norm.hi - norm.lo), 0, 1))
    assert loaded.apply(test).max() == 1.0
    saved = json.loads(path.read_text())
    assert set(saved) == {"lo", "hi", "percentiles", "n_train_cells"}
    assert list(tmp_path.joinpath("sub").iterdir()) == [path]  # no temporary file left


def test_bad_fits_and_files(tmp_path):
    with pytest.raises(ValueError, match="coincide"):
        TCNormalizer.fit(np.full(10, 3.0))
    with pytest.raises(ValueError, match="non-finite"):
        TCNormalizer.fit([1.0, np.nan, 2.0])
    with pytest.raises(ValueError, match="no training cells"):
        TCNormalizer.fit([])
    with pytest.raises(ValueError, match="percentiles"):
        TCNormalizer.fit([1.0, 2.0], (99.0, 1.0))
    bad = tmp_path / "n.json"
    bad.write_text('{"lo": 1.0}')
    with pytest.raises(ValueError, match="lacks"):
        TCNormalizer.load(bad)
    with pytest.raises(ValueError, match="cannot read"):
        TCNormalizer.load(tmp_path / "missing.json")


def test_default_yaml_percentiles():
    cfg = yaml.safe_load(CONF.read_text())
    assert tuple(cfg["normalize"]["percentiles"]) == (1.0, 99.0)
    assert TCNormalizer.fit(np.arange(101.0), cfg["normalize"]["percentiles"]).lo == 1.0
