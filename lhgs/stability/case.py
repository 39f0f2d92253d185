"""One stiff case: what it exercises, what must happen, and what did."""

from __future__ import annotations

import traceback
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path


@dataclass(frozen=True)
class Observation:
    observed: str  # what happened, in words
    worst: float | None  # the case's figure: worst relative error, or gradient norm (see ``figure``)
    passed: bool


@dataclass(frozen=True)
class Case:
    name: str
    module: str
    expected: str
    figure: str  # what ``worst`` measures
    check: Callable[[], Observation]

    def run(self) -> Observation:
        try:
            return self.check()
        except Exception as err:  # an unplanned exception is a failed case, reported as such
            last = traceback.extract_tb(err.__traceback__)[-1]
            return Observation(f"unexpected {type(err).__name__}: {err} ({Path(last.filename).name}:{last.lineno})",
                               None, False)
