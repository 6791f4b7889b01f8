"""The project's error for bad input: one line naming the file and the cause."""

from __future__ import annotations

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
