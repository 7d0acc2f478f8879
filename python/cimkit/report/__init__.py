"""The report family: the evaluation report (`document.report`, `cimkit report`), its fidelity
table (`fidelity`), its figures and tables (`figures`), the studies over the evaluation grid
(`studies`: the safety-margin sweep, the pilot-site study) and the results rows they all read
(`rows`). Bottom to top: rows, figures, fidelity, document; studies beside document."""

from cimkit.report.document import report
from cimkit.report.rows import load_rows

__all__ = ["load_rows", "report"]
