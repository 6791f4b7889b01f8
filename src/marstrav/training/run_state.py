"""run.json beside a variant's checkpoints: what they were trained from, the MLflow run
and, once the train stage has finished, its duration. Read by training (to resume), by
evaluation (to link its run to the model's) and by the report (stage durations)."""

from __future__ import annotations

import json
from pathlib import Path

from marstrav.errors import InputError

_TYPES = {"fingerprint": str, "mlflow_run_id": str, "duration_s": (int, float)}


def read_run_state(path: Path) -> dict:
    """run.json at `path` ({} if there is none): `fingerprint`, `mlflow_run_id`, `duration_s`.

    Bad JSON, or a field of the wrong type, is an InputError naming the file.
    """
    path = Path(path)
    if not path.is_file():
        return {}
    try:
        state = json.loads(path.read_text())
    except (UnicodeDecodeError, json.JSONDecodeError) as err:
        raise InputError(path, f"not valid JSON ({err}); re-run the train stage") from None
    if not isinstance(state, dict):
        raise InputError(path, f"expected a JSON object, got {type(state).__name__}; re-run the train stage")
    for key, types in _TYPES.items():
        value = state.get(key)
        if value is not None and (not isinstance(value, types) or isinstance(value, bool)):
            raise InputError(
                path,
                f"{key} is {value!r}, not a {'number' if key == 'duration_s' else 'string'}; re-run the train stage",
            )
    return state
