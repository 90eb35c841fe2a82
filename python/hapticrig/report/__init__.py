"""The HTML report and the demo's typed results.

* :mod:`~hapticrig.report.page` -- the page writer (:class:`Report` of
  :class:`Section` s with :class:`Table` s and :class:`Figure` s);
* :mod:`~hapticrig.report.results` -- ``results.json`` as typed objects
  (:class:`DemoResults`, :func:`load_results`);
* :mod:`~hapticrig.report.figures` -- one PNG per result;
* :mod:`~hapticrig.report.demo_report` -- :func:`write_report`, the page of a
  demo's results, a model and/or an envelope.
"""

from __future__ import annotations

from .demo_report import write_report
from .page import Figure, Report, Section, Table
from .results import (
    RESULTS_SCHEMA,
    DemoResults,
    EnvelopeVerdict,
    Fig20,
    Fig20Row,
    Fig21,
    ForceHistory,
    GainsCheck,
    Identification,
    ImpulseRun,
    LoopRun,
    MaliciousOnset,
    Prediction,
    Recommended,
    RegionGains,
    ResultsError,
    load_results,
)

__all__ = [
    "RESULTS_SCHEMA",
    "DemoResults",
    "EnvelopeVerdict",
    "Fig20",
    "Fig20Row",
    "Fig21",
    "Figure",
    "ForceHistory",
    "GainsCheck",
    "Identification",
    "ImpulseRun",
    "LoopRun",
    "MaliciousOnset",
    "Prediction",
    "Recommended",
    "RegionGains",
    "Report",
    "ResultsError",
    "Section",
    "Table",
    "load_results",
    "write_report",
]
