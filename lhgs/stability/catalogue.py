"""The catalogue: every case, run in order, written as a table (CSV and Markdown)."""

from __future__ import annotations

from pathlib import Path

import pandas as pd

from lhgs.run.atomic import write_text_atomic
from lhgs.stability import geometry_cases, render_cases
from lhgs.stability.capture_cases import Rooms
from lhgs.stability.capture_cases import cases as capture_cases
from lhgs.stability.case import Case

COLUMNS = ("case", "module", "expected", "observed", "figure", "worst", "pass")


def all_cases(rooms: Rooms) -> list[Case]:
    return render_cases.cases() + geometry_cases.cases() + capture_cases(rooms)


def run_catalogue(only: str | None = None, progress=print) -> pd.DataFrame:
    rooms = Rooms()
    rows = []
    try:
        for case in all_cases(rooms):
            if only and only not in case.name:
                continue
            seen = case.run()
            rows.append({"case": case.name, "module": case.module, "expected": case.expected, "observed": seen.observed,
                         "figure": case.figure, "worst": seen.worst, "pass": seen.passed})
            if progress is not None:
                progress(f"{'pass' if seen.passed else 'FAIL'}: {case.name}: {seen.observed}")
    finally:
        rooms.close()
    return pd.DataFrame(rows, columns=list(COLUMNS))


def write_tables(table: pd.DataFrame, out: str | Path) -> Path:
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    write_text_atomic(out / "stability.csv", table.to_csv(index=False))
    lines = [f"# Stability: {int(table['pass'].sum())} of {len(table)} cases pass", "",
             "| " + " | ".join(COLUMNS) + " |", "|" + "---|" * len(COLUMNS)]
    for _, row in table.iterrows():
        worst = "-" if row["worst"] is None or pd.isna(row["worst"]) else f"{row['worst']:.3g}"
        cells = [str(row["case"]), row["module"], row["expected"], str(row["observed"]).replace("|", "/"),
                 row["figure"], worst, "pass" if row["pass"] else "**FAIL**"]
        lines.append("| " + " | ".join(cells) + " |")
    write_text_atomic(out / "stability.md", "\n".join(lines) + "\n")
    return out / "stability.md"
