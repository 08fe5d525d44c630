"""One subject over their sessions: ``aanexo subject report`` (docs/progress.md).

- :mod:`~aanexo.progress.smoothness`: SPARC and LDLJ of a movement's speed, as published;
- :mod:`~aanexo.progress.metrics`: one session's numbers from its log (a row of the per-session
  table, and one row a movement);
- :mod:`~aanexo.progress.trend`: a metric's trend over the sessions against their noise;
- :mod:`~aanexo.progress.series`: the metrics of the trend, their words and units, their
  values over the sessions;
- :mod:`~aanexo.progress.figures` and :mod:`~aanexo.progress.text`: the figures and the words,
  written as ``report.md`` and a self-contained ``report.html`` by
  :mod:`~aanexo.progress.document`;
- :mod:`~aanexo.progress.report`: the command's work — the logs found, checked and read, the
  tables written, then the rest;
- :mod:`~aanexo.progress.virtual`: the session logs of a virtual subject, to try it on.
"""
