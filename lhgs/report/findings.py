"""The ranking of a report's headline tables in words: which leads are real, which rows are tied,
which columns could not be tested, and what the ± means."""

from __future__ import annotations

from lhgs.eval.metrics.metric_table import METRICS
from lhgs.report.ranking import INTERVAL, MIN_UNITS, RESAMPLES, Lead, Ranking
from lhgs.report.tables import Table

HEADLINE = ("psnr_ttr", "psnr")  # the tables whose ranking is put in words


def findings(seeds: list[int], tables: dict[str, Table], ranks: dict[str, dict[str, Ranking]]) -> list[str]:
    """Markdown lines: the ±, the marks, then a bullet per column of each headline table."""
    lines = [spread_line(seeds), "", marks_line(), ""]
    return lines + [f"- {line}" for m in HEADLINE
                    for line in lead_lines(m, tables[m], ranks[m], METRICS[m].unit, METRICS[m].digits)] + [""]


def spread_line(seeds: list[int]) -> str:
    """What a cell and its ± are, for a study run on ``seeds``."""
    if len(seeds) < 2:
        return f"One seed ({', '.join(map(str, seeds))}): each cell is one run, with no ±."
    return (f"Cells are the mean over seeds ± the sample standard deviation over seeds ({len(seeds)} seeds: "
            f"{', '.join(map(str, seeds))}); the mean column's ± is the standard deviation over seeds of each "
            "seed's mean over scenes (none where a seed misses a scene).")


def marks_line() -> str:
    low, high = INTERVAL
    return (f"Marks (**best**, _second_, ≈ tied) come from a paired bootstrap ({RESAMPLES} resamples, "
            f"{high - low:g} % percentile interval of the mean difference) over a scene column's seeds or the "
            "mean column's scene×seed pairs: best only where the lead over the runner-up is real, second only "
            "where best is and the runner-up's lead over the third is real; otherwise the leader and the rows "
            f"not told apart from it are tied. A column with fewer than {MIN_UNITS} paired units has no marks.")


def lead_lines(metric: str, table: Table, ranks: dict[str, Ranking], unit: str, digits: int) -> list[str]:
    """One line per column of ``metric``'s table (a single line for the scene columns of a
    one-seed study, which cannot be tested)."""
    one_seed = table.units.columns.get_level_values("seed").nunique() < 2
    lines = [f"{metric}: one seed: per-scene columns are not tested"] if one_seed else []
    for column, ranking in ranks.items():
        if column == "mean" or not one_seed:
            name = "mean column" if column == "mean" else column
            units = "scene×seed pairs" if column == "mean" else "seeds"
            lines.append(f"{metric}, {name}: " + _words(ranking, units, unit, digits))
    return lines


def _words(ranking: Ranking, units: str, unit: str, digits: int) -> str:
    """One column's ranking as a clause: its leads, or its tie, or why it has no marks."""
    if not ranking.leads:
        return "fewer than two rows with a number, nothing ranked"
    lead = ranking.leads[0]
    if not lead.tested:
        return f"not tested ({lead.n} paired {units}, fewer than {MIN_UNITS})"
    if not lead.real:
        others = ", ".join(f"{t.second} {_interval(t, units, digits)}" for t in ranking.leads)
        return f"tied: {lead.first} with {others}"
    words = _real(lead, units, unit, digits)
    for after in ranking.leads[1:]:  # the runner-up against the third
        words += "; " + (_real(after, units, unit, digits) if after.real else
                         f"{after.first} and {after.second} not told apart {_interval(after, units, digits)}")
    return words


def _real(lead: Lead, units: str, unit: str, digits: int) -> str:
    return (f"{lead.first} leads {lead.second} by {lead.diff:.{digits}f} {unit} (95 % interval "
            f"{lead.low:.{digits}f} to {lead.high:.{digits}f} over {lead.n} {units})")


def _interval(lead: Lead, units: str, digits: int) -> str:
    if not lead.tested:
        return f"(not tested: {lead.n} paired {units})"
    return f"(interval {lead.low:.{digits}f} to {lead.high:.{digits}f} over {lead.n} {units})"
