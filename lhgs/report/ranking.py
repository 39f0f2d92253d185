"""Which rows of a table column carry a mark: best and second only where a paired bootstrap says
the lead is real, otherwise the rows the leader is not told apart from are tied.

One column at a time. Units: a scene column's seeds; the mean column's (scene, seed) pairs. Rows
without a number in the column take no part; the others are ordered by the column's value (per
metric direction; metrics without one get no marks). Two rows are compared on the units both
have: the mean of their per-unit differences (positive = the better-ordered row better) and its
percentile interval over B resamples of those units with replacement. A lead is real when the
interval's lower end is above 0 (so all-zero differences are a tie).

- leader vs runner-up real: the leader is ``best``; the runner-up is ``second`` if there are at
  least three rows and its own lead over the third is real.
- not real: the leader and every row whose difference from it is not real are ``tied``.
- fewer than MIN_UNITS common units between leader and runner-up: no test, no marks; a row with
  fewer common units with the leader is not tied either (nothing says it is).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pandas as pd

from lhgs.eval.metrics.metric_table import METRICS
from lhgs.report.tables import Table

RESAMPLES = 2000
SEED = 0  # a fixed generator per comparison: reports are byte-reproducible, in any order
INTERVAL = (2.5, 97.5)  # percent: the 95 % percentile interval
# Fewer than three units cannot tell a lead from chance: two same-sign differences happen one
# time in four with no lead at all.
MIN_UNITS = 3


@dataclass(frozen=True)
class Lead:
    """``first`` against ``second`` on their ``n`` common units: the mean difference and its
    interval, in the metric's units, signed so that positive means ``first`` is better."""

    first: str
    second: str
    diff: float
    low: float
    high: float
    n: int

    @property
    def tested(self) -> bool:
        return self.n >= MIN_UNITS

    @property
    def real(self) -> bool:
        return self.tested and self.low > 0

    @property
    def excludes_zero(self) -> bool:
        """The interval lies on one side of 0, either (a real difference whichever row leads)."""
        return self.tested and (self.low > 0 or self.high < 0)


@dataclass(frozen=True)
class Ranking:
    """``marks``: row -> best | second | tied; ``leads``: the comparisons behind them, the first
    the leader against the runner-up (empty with fewer than two rows), then the runner-up against
    the third (after a real lead) or the leader against each other tied row."""

    marks: dict[str, str]
    leads: tuple[Lead, ...]


def rank_table(table: Table, metric: str) -> dict[str, Ranking]:
    """Column (scenes, then ``mean``) -> its ranking; empty for a metric without a direction."""
    better = METRICS[metric].better if metric in METRICS else None  # lhgs.eval.metrics.metric_table
    if better is None:
        return {}
    out = {s: rank_column(table.mean[s], table.units[s], better) for s in table.mean.columns if s != "mean"}
    out["mean"] = rank_column(table.mean["mean"], table.units, better)
    return out


def rank_column(shown: pd.Series, units: pd.DataFrame, better: int) -> Ranking:
    """``shown``: the column's value per row; ``units``: rows by units, NaN where a row lacks one;
    ``better``: +1 if higher is better, -1 if lower."""
    order = list((-better * shown).dropna().sort_values(kind="stable").index)
    if len(order) < 2:
        return Ranking({}, ())
    lead = compare(units, order[0], order[1], better)
    if not lead.tested:
        return Ranking({}, (lead,))
    if lead.real:
        marks, leads = {order[0]: "best"}, [lead]
        if len(order) >= 3:
            leads.append(compare(units, order[1], order[2], better))
            if leads[-1].real:
                marks[order[1]] = "second"
        return Ranking(marks, tuple(leads))
    tied = [c for c in (compare(units, order[0], r, better) for r in order[1:]) if c.tested and not c.real]
    return Ranking({order[0]: "tied", **{c.second: "tied" for c in tied}}, tuple(tied))


def compare(units: pd.DataFrame, first: str, second: str, better: int) -> Lead:
    """Paired bootstrap of ``first`` - ``second`` (times ``better``) over their common units."""
    diff = (better * (units.loc[first] - units.loc[second])).dropna().to_numpy(float)
    if len(diff) < MIN_UNITS:
        return Lead(first, second, float(diff.mean()) if len(diff) else math.nan, math.nan, math.nan, len(diff))
    picks = np.random.default_rng(SEED).integers(0, len(diff), size=(RESAMPLES, len(diff)))
    low, high = np.percentile(diff[picks].mean(axis=1), INTERVAL)
    return Lead(first, second, float(diff.mean()), float(low), float(high), len(diff))
