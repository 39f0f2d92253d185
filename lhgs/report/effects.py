"""The effect of each grid axis: every row against its partner that differs from it only in that
axis's value, paired run by run on the (scene, seed) units both have.

An axis is a key of the grid file's ``[grid]`` table other than ``method``, with two or more
values (``scene_scale_rule = ["cameras", "points"]``); its first value is the baseline. A row at
another value is compared with the row that has the baseline there and every other axis the same
(``method=3dgs``: 3DGS under the points rule against 3DGS under the camera rule). The numbers are
the mean difference, row minus partner, in the metric's units, and its 95 % percentile interval
from the ranking's paired bootstrap (``lhgs.report.ranking.compare``), per scene over its seeds
and over all scene×seed pairs. An interval that excludes 0 is a real effect, in either direction.
Rows come from the sweep index's ``axes`` (an index written before they were recorded has none,
and the report then has no such section).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import pandas as pd

from lhgs.report.collect import Row
from lhgs.report.ranking import MIN_UNITS, Lead, compare
from lhgs.report.tables import Table

ALL = "all"  # the column over every scene×seed pair
NOT_AN_AXIS = ("method",)  # compared across by the ranking, not paired


@dataclass(frozen=True)
class Pair:
    """``row`` (``axis`` = ``level``) and its ``partner`` (``axis`` = ``baseline``), whose other
    axes are ``rest``."""

    axis: str
    level: str
    baseline: str
    rest: str
    row: str
    partner: str


@dataclass(frozen=True)
class Effect(Pair):
    """A pair measured on one metric. ``leads``: column (each scene, then ``ALL``) -> the paired
    comparison, ``first`` the row."""

    leads: dict[str, Lead]


def pairs(rows: list[Row]) -> list[Pair]:
    """Every row paired with its partner, axis by axis in grid order (the same for every metric)."""
    axes_of = {r.label: r.axes for r in sorted(rows, key=lambda r: r.row) if r.axes}
    keys = list(dict.fromkeys(k for axes in axes_of.values() for k in axes if k not in NOT_AN_AXIS))
    found = []
    for key in keys:
        levels = list(dict.fromkeys(axes[key] for axes in axes_of.values() if key in axes))
        if len(levels) < 2:
            continue
        by_rest = {}
        for label, axes in axes_of.items():
            rest = tuple((k, v) for k, v in axes.items() if k != key)
            by_rest.setdefault(rest, {})[axes.get(key)] = label
        for rest, labels in by_rest.items():
            partner = labels.get(levels[0])
            for level in levels[1:]:
                if partner is not None and level in labels:
                    found.append(Pair(key, level, levels[0], ", ".join(f"{k}={v}" for k, v in rest),
                                      labels[level], partner))
    return found


def axis_effects(found: list[Pair], table: Table) -> list[Effect]:
    """Each pair of ``found`` measured on ``table``'s units."""
    return [Effect(**vars(p), leads=_leads(table, p.row, p.partner)) for p in found]


def _leads(table: Table, row: str, partner: str) -> dict[str, Lead]:
    units = table.units.loc[[row, partner]]
    scenes = list(dict.fromkeys(units.columns.get_level_values("scene")))
    out = {scene: compare(units[scene], row, partner, better=1) for scene in scenes}
    out[ALL] = compare(units, row, partner, better=1)
    return out


def effects_frame(effects: list[Effect], metric: str) -> pd.DataFrame:
    """One line per effect and column: the tidy form (``effects.csv``)."""
    return pd.DataFrame([{"metric": metric, "axis": e.axis, "level": e.level, "baseline": e.baseline,
                          "rest": e.rest, "column": column, "diff": lead.diff, "low": lead.low, "high": lead.high,
                          "n": lead.n, "real": lead.excludes_zero}
                         for e in effects for column, lead in e.leads.items()],
                        columns=["metric", "axis", "level", "baseline", "rest", "column", "diff", "low", "high",
                                 "n", "real"])


def effects_markdown(effects: list[Effect], unit: str, digits: int) -> list[str]:
    """Per axis and level, a table of the other axes' values by columns; a real effect in bold."""
    lines = []
    for axis, level, baseline in dict.fromkeys((e.axis, e.level, e.baseline) for e in effects):
        group = [e for e in effects if (e.axis, e.level, e.baseline) == (axis, level, baseline)]
        columns = list(group[0].leads)
        lines += [f"`{axis}` = {level} against {baseline} ({unit}, {level} minus {baseline}; n = k: only k "
                  f"paired runs, fewer than {MIN_UNITS}, no interval):", "",
                  "| | " + " | ".join(columns) + " |", "|---" * (len(columns) + 1) + "|"]
        lines += [f"| {e.rest or axis} | " + " | ".join(_cell(e.leads[c], digits) for c in columns) + " |"
                  for e in group]
        lines.append("")
    return lines


def _cell(lead: Lead, digits: int) -> str:
    if math.isnan(lead.diff):
        return "-"
    if not lead.tested:
        return f"{lead.diff:+.{digits}f} (n = {lead.n})"
    text = f"{lead.diff:+.{digits}f} ({lead.low:+.{digits}f} to {lead.high:+.{digits}f})"
    return f"**{text}**" if lead.excludes_zero else text
