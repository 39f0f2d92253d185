"""Shared benchmark fixtures. ``render_report`` collects the renderer benchmark's figures;
the session prints them as one table and, with ``LHGS_RENDER_REPORT=path``, writes it there."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

import lhgs  # noqa: F401  (first: the numerics pins, before torch is imported)
from lhgs import numerics_mkl
from render_report import RenderReport

_REPORT = RenderReport()


def pytest_configure(config):
    # MKL's code path is fixed when the process starts: the session starts again with it, before
    # any benchmark imports torch.
    numerics_mkl.restart_pytest(config)


@pytest.fixture(scope="session")
def render_report() -> RenderReport:
    return _REPORT


def pytest_terminal_summary(terminalreporter) -> None:
    if not _REPORT.seconds:
        return
    _REPORT.load_average = os.getloadavg()
    text = _REPORT.markdown()
    terminalreporter.write_sep("=", "renderer benchmark summary")
    terminalreporter.write(text)
    target = os.environ.get("LHGS_RENDER_REPORT")
    if target:
        Path(target).write_text(text)
