"""InputError survives the trip from a worker process (joblib pickles it)."""

import pickle

import pytest
from joblib import Parallel, delayed

from marstrav.errors import InputError
from marstrav.io.messages import BagError


@pytest.mark.parametrize("cls", [InputError, BagError])
def test_input_error_pickles_with_its_file_and_cause(cls):
    again = pickle.loads(pickle.dumps(cls("data/bags/x", "truncated")))
    assert type(again) is cls and (again.source, again.cause) == ("data/bags/x", "truncated")
    assert str(again) == "data/bags/x: truncated"


def test_input_error_from_a_worker_process_keeps_its_one_line(tmp_path):
    from marstrav.io.bag_reader import _bag_dir  # raises BagError(path, "no such bag")

    missing = tmp_path / "b1"
    with pytest.raises(BagError, match=f"^{missing}: no such bag$"):
        Parallel(n_jobs=2)(delayed(_bag_dir)(missing) for _ in range(2))
