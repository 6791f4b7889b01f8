"""The project's error for bad input: one line naming the file and the cause."""

from __future__ import annotations

import pickle
from pathlib import Path


class InputError(Exception):
    """Bad input (file, config value, network source). Stages print it as one line."""

    def __init__(self, source: str | Path | None, cause: str):
        self.source = str(source) if source is not None else None
        self.cause = cause
        super().__init__(f"{self.source}: {cause}" if self.source else cause)

    def __reduce__(self):
        # (source, cause), not the joined message: a worker process's error must reach
        # the stage intact (joblib pickles it), else its one line is lost
        return type(self), (self.source, self.cause)


def unreadable_file_cause(error: BaseException) -> str:
    """One clause for a file torch or safetensors could not read, without torch's advice.

    torch's weights_only refusal suggests ``weights_only=False``, i.e. running the
    file's pickled code; never pass that on.
    """
    text = str(error).strip().splitlines()[0] if str(error).strip() else ""
    if isinstance(error, pickle.UnpicklingError) or "weights_only" in str(error) or "Weights only" in str(error):
        return "not a PyTorch tensor file (not a zip checkpoint, or it holds objects other than tensors)"
    if "central directory" in text or "zip archive" in text:
        return "truncated or corrupt (its zip directory is missing)"
    return f"{type(error).__name__}: {text}"[:200]


class ConfigError(InputError, ValueError):
    """A config value the schema's types allow but the code cannot use (a range, a choice).

    Raised by the config dataclasses' checks (`__post_init__`); a ValueError too, so
    library callers may catch it as one. Stages print it as one line (`stage_main`).
    """

    def __init__(self, key: str, cause: str, source: str | Path | None = None):
        self.key = key
        super().__init__(source, f"{key}: {cause}")

    def __reduce__(self):
        return type(self), (self.key, self.cause.removeprefix(f"{self.key}: "), self.source)
