"""LaTeX tables in the paper's layout with pandas' Styler: booktabs rules, methods (or ablation
rows, in grid order) as rows, scenes and then PSNR/SSIM/LPIPS as columns, a mean column, the
best and second best of each column (ties share the mark) marked with macros a paper can
restyle, and cells shown from another row's run (``lhgs.sweep.plan``) with a third:

    \\providecommand{\\best}[1]{\\textbf{#1}}
    \\providecommand{\\second}[1]{\\underline{#1}}
    \\providecommand{\\reused}{$^{*}$}

The paper's numbers, where the study has a counterpart, follow as rows marked "(paper)" and take
no part in the ranking.
"""

from __future__ import annotations

import math

import pandas as pd

# Direction of each metric: +1 higher is better.
BETTER = {"psnr": 1, "ssim": 1, "lpips": -1, "psnr_ttr": 1, "ssim_ttr": 1, "lpips_ttr": -1, "depth_abs_rel": -1}
NAMES = {"psnr": "PSNR$\\uparrow$", "ssim": "SSIM$\\uparrow$", "lpips": "LPIPS$\\downarrow$",
         "psnr_ttr": "PSNR$\\uparrow$", "ssim_ttr": "SSIM$\\uparrow$", "lpips_ttr": "LPIPS$\\downarrow$"}
DIGITS = {"psnr": 2, "psnr_ttr": 2}
PREAMBLE = ("\\providecommand{\\best}[1]{\\textbf{#1}}\n\\providecommand{\\second}[1]{\\underline{#1}}\n"
            "\\providecommand{\\reused}{$^{*}$}\n")


def paper_table(tables: dict[str, pd.DataFrame], caption: str, label: str,
                paper: pd.DataFrame | None = None, reused: set[tuple[str, str]] = frozenset()) -> str:
    """``tables``: metric -> rows by scenes (+ mean), as ``lhgs.report.tables.per_scene``; ``paper``:
    rows by (scene, metric), the paper's numbers, or None; ``reused``: (row, scene) cells shown
    from another row's run (marked ``\\reused``)."""
    metrics = list(tables)
    scenes = list(next(iter(tables.values())).columns)
    columns = pd.MultiIndex.from_tuples([(s, NAMES.get(m, m)) for s in scenes for m in metrics])
    rows = list(next(iter(tables.values())).index)
    body = pd.DataFrame(index=rows, columns=columns, dtype=object)
    for m in metrics:
        for s in scenes:
            marked = {i for i, r in enumerate(rows) if (r, s) in reused}
            body[(s, NAMES.get(m, m))] = _ranked(tables[m][s], m, marked)
    if paper is not None and not paper.empty:
        extra = pd.DataFrame("", index=[f"{r} (paper)" for r in paper.index], columns=columns, dtype=object)
        for (s, m) in paper.columns:
            if (s, NAMES.get(m, m)) in columns:
                extra[(s, NAMES.get(m, m))] = [_num(v, m) for v in paper[(s, m)]]
        body = pd.concat([body, extra])
    body.index = [_escape(str(i)) for i in body.index]
    body.columns = pd.MultiIndex.from_tuples([(_escape(s), m) for s, m in body.columns])
    styler = body.style
    tex = styler.to_latex(hrules=True, multicol_align="c", column_format="l" + "c" * len(columns),
                          caption=caption, label=label, position="t", position_float="centering")
    return PREAMBLE + tex


def _ranked(values: pd.Series, metric: str, reused: set[int] = frozenset()) -> list[str]:
    """Cells of one column: the best value(s) in ``\\best``, the next distinct value(s) in
    ``\\second``; positions in ``reused`` get the ``\\reused`` mark."""
    sign = BETTER.get(metric, 1)
    ranks = sorted({round(sign * v, 9) for v in values if _finite(v)}, reverse=True)
    out = []
    for i, v in enumerate(values):
        text = _num(v, metric)
        if _finite(v) and round(sign * v, 9) == ranks[0]:
            text = f"\\best{{{text}}}"
        elif _finite(v) and len(ranks) > 1 and round(sign * v, 9) == ranks[1]:
            text = f"\\second{{{text}}}"
        out.append(text + ("\\reused" if i in reused else ""))
    return out


def _num(value, metric: str) -> str:
    if not _finite(value):
        return "--"
    return f"{value:.{DIGITS.get(metric, 3)}f}"


def _finite(value) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)


def _escape(text: str) -> str:
    text = text.replace("\\", "\0")  # a placeholder, so the braces of its macro stay unescaped
    for a, b in (("&", "\\&"), ("%", "\\%"), ("_", "\\_"), ("#", "\\#"), ("$", "\\$"),
                 ("{", "\\{"), ("}", "\\}"), ("~", "\\textasciitilde{}"), ("^", "\\textasciicircum{}")):
        text = text.replace(a, b)
    return text.replace("\0", "\\textbackslash{}").replace("†", "$^\\dagger$")
