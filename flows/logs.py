"""Prefect's logs of a crustflow error: the CLI prints the error once, as one line with its exit code, so
the traceback Prefect logs when a flow run raises it is demoted to debug (shown with ``--verbose``)."""
from __future__ import annotations

import logging

from crustflow.errors import CrustflowError

PREFECT_RUN_LOGGERS = ("prefect.flow_runs", "prefect.task_runs", "prefect.flow_engine", "prefect.task_engine")


class DemoteCrustflowErrors(logging.Filter):
    """A record carrying a CrustflowError becomes a debug record, dropped unless ``show_debug``."""

    def __init__(self, show_debug: bool = False):
        super().__init__("crustflow-errors")
        self.show_debug = show_debug

    def filter(self, record: logging.LogRecord) -> bool:
        exc = record.exc_info[1] if record.exc_info else None
        if not isinstance(exc, CrustflowError):
            return True
        record.levelno, record.levelname = logging.DEBUG, "DEBUG"
        return self.show_debug


def demote_crustflow_errors(show_debug: bool = False) -> None:
    """Install (once) the filter on the loggers of Prefect's flow and task runs."""
    for name in PREFECT_RUN_LOGGERS:
        logger = logging.getLogger(name)
        for old in [f for f in logger.filters if isinstance(f, DemoteCrustflowErrors)]:
            logger.removeFilter(old)
        logger.addFilter(DemoteCrustflowErrors(show_debug))
