"""One subject over their sessions: ``aanexo subject report`` (docs/progress.md).

- :mod:`~aanexo.progress.smoothness`: SPARC and LDLJ of a movement's speed, as published;
- :mod:`~aanexo.progress.metrics`: one session's numbers from its log (a row of the per-session
  table, and one row a movement);
- :mod:`~aanexo.progress.trend`: a metric's trend over the sessions against their noise;
- :mod:`~aanexo.progress.report`: the report — tables, figures, text (``report.md``, a
  self-contained ``report.html``), written through :mod:`~aanexo.progress.document`;
- :mod:`~aanexo.progress.virtual`: the session logs of a virtual subject, to try it on.
"""
