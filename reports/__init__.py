"""The report builder: a run's tables in, one self-contained HTML file out."""

from reports.build import build_index, build_report

__all__ = ["build_index", "build_report"]
