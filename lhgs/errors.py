"""Error types whose messages always name the file, the field and the offending value."""

from __future__ import annotations

from pathlib import Path


class LhgsError(Exception):
    """Base class: an error a user can act on, printed as one line by the CLI."""


class CaptureError(LhgsError):
    """A capture folder violates the capture format.

    The message reads ``<file>: <key> = <value>: <problem>`` so that one line tells
    the user where to look and what is wrong.
    """

    def __init__(self, file: str | Path, key: str, value: object, problem: str):
        self.file, self.key, self.value, self.problem = str(file), key, value, problem
        shown = repr(value)
        if len(shown) > 80:
            shown = shown[:77] + "..."
        super().__init__(f"{self.file}: {key} = {shown}: {problem}")


class ConfigError(LhgsError):
    """A config file or dict has an unknown key, a wrong type or an invalid value."""

    def __init__(self, source: str, key: str, problem: str):
        self.source, self.key, self.problem = source, key, problem
        super().__init__(f"{source}: {key}: {problem}")


class InitError(LhgsError):
    """An initialization cannot produce a usable result from this capture (for example
    too few feature matches on a textureless capture)."""

    def __init__(self, capture: str | Path, init: str, problem: str):
        self.capture, self.init, self.problem = str(capture), init, problem
        super().__init__(f"{self.capture}: init {init}: {problem}")
