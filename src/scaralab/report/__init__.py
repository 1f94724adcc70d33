"""Results on disk: the reproduction's report (HTML, Markdown, figures), metrics.json/csv and the saved runs."""

from .document import metrics_document, metrics_rows
from .reproduction import ReportFiles, report_blocks, reproduction_figures, write_reproduction

__all__ = [
    "ReportFiles",
    "metrics_document",
    "metrics_rows",
    "report_blocks",
    "reproduction_figures",
    "write_reproduction",
]
