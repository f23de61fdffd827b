"""Reports a person opens: one self-contained HTML page per run (``--report FILE.html``).

:mod:`twin.report.html` builds the page from a :class:`twin.report.html.Report` (plain data:
words, tables, PNG bytes); :mod:`twin.report.pages` turns the results of ``validate``,
``evaluate``, ``simulate`` and ``whatif`` into such a report, with their figures.
"""
