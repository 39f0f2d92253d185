"""LaTeX tables in the paper's layout with pandas' Styler: booktabs rules, methods (or ablation
rows, in grid order) as rows, scenes and then PSNR/SSIM/LPIPS as columns, a mean column. Each
cell is the mean over seeds followed by its spread over seeds in ``\\pmstd`` (none with one
seed); the marks of ``lhgs.report.ranking`` (best, second, tied: decided by a paired bootstrap)
and cells shown from another row's run (``lhgs.sweep.plan``) are macros a paper can restyle:

    \\providecommand{\\best}[1]{\\textbf{#1}}
    \\providecommand{\\second}[1]{\\underline{#1}}
    \\providecommand{\\tied}[1]{#1$^{\\approx}$}
    \\providecommand{\\reused}{$^{*}$}
    \\providecommand{\\pmstd}[1]{\\,{\\scriptsize$\\pm$#1}}

A camera-ready table that should not show the spreads defines ``\\newcommand{\\pmstd}[1]{}``
before ``\\input``-ing the table (``\\providecommand`` leaves an existing definition alone).

The paper's numbers, where the study has a counterpart, follow as rows marked "(paper)" and take
no part in the ranking.
"""

from __future__ import annotations

import math

import pandas as pd

from lhgs.eval.metrics.metric_table import METRICS
from lhgs.report.ranking import Ranking
from lhgs.report.tables import Table

PREAMBLE = ("\\providecommand{\\best}[1]{\\textbf{#1}}\n\\providecommand{\\second}[1]{\\underline{#1}}\n"
            "\\providecommand{\\tied}[1]{#1$^{\\approx}$}\n\\providecommand{\\reused}{$^{*}$}\n"
            "\\providecommand{\\pmstd}[1]{\\,{\\scriptsize$\\pm$#1}}\n")
MACROS = {"best": "\\best", "second": "\\second", "tied": "\\tied"}


def paper_table(tables: dict[str, Table], ranks: dict[str, dict[str, Ranking]], caption: str, label: str,
                paper: pd.DataFrame | None = None, reused: set[tuple[str, str]] = frozenset()) -> str:
    """``tables``: metric -> its table (``lhgs.report.tables.per_scene``); ``ranks``: metric ->
    column -> its ranking (``lhgs.report.ranking.rank_table``); ``paper``: rows by (scene, metric),
    the paper's numbers, or None; ``reused``: (row, scene) cells shown from another row's run
    (marked ``\\reused``)."""
    metrics = list(tables)
    first = next(iter(tables.values())).mean
    scenes, rows = list(first.columns), list(first.index)
    columns = pd.MultiIndex.from_tuples([(s, _header(m)) for s in scenes for m in metrics])
    body = pd.DataFrame(index=rows, columns=columns, dtype=object)
    for m in metrics:
        for s in scenes:
            marks = ranks[m][s].marks if s in ranks[m] else {}
            body[(s, _header(m))] = [_cell(tables[m].mean.loc[r, s], tables[m].std.loc[r, s], m, marks.get(r))
                                          + ("\\reused" if (r, s) in reused else "") for r in rows]
    if paper is not None and not paper.empty:
        extra = pd.DataFrame("", index=[f"{r} (paper)" for r in paper.index], columns=columns, dtype=object)
        for (s, m) in paper.columns:
            if (s, _header(m)) in columns:
                extra[(s, _header(m))] = [_num(v, m) for v in paper[(s, m)]]
        body = pd.concat([body, extra])
    body.index = [_escape(str(i)) for i in body.index]
    body.columns = pd.MultiIndex.from_tuples([(_escape(s), m) for s, m in body.columns])
    styler = body.style
    tex = styler.to_latex(hrules=True, multicol_align="c", column_format="l" + "c" * len(columns),
                          caption=caption, label=label, position="t", position_float="centering")
    return PREAMBLE + tex


def _cell(value, spread, metric: str, mark: str | None) -> str:
    """One cell: the value, its spread in ``\\pmstd`` where both are numbers, in its mark's macro."""
    text = _num(value, metric)
    if _finite(value) and _finite(spread):
        text += f"\\pmstd{{{_num(spread, metric)}}}"
    return f"{MACROS[mark]}{{{text}}}" if mark else text


def _num(value, metric: str) -> str:
    if not _finite(value):
        return "--"
    return f"{value:.{METRICS[metric].digits}f}"


def _header(metric: str) -> str:
    return METRICS[metric].latex


def _finite(value) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)


def _escape(text: str) -> str:
    text = text.replace("\\", "\0")  # a placeholder, so the braces of its macro stay unescaped
    for a, b in (("&", "\\&"), ("%", "\\%"), ("_", "\\_"), ("#", "\\#"), ("$", "\\$"),
                 ("{", "\\{"), ("}", "\\}"), ("~", "\\textasciitilde{}"), ("^", "\\textasciicircum{}")):
        text = text.replace(a, b)
    return text.replace("\0", "\\textbackslash{}").replace("†", "$^\\dagger$")
