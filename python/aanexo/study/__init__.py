"""Studies at scale: Monte-Carlo robustness, parameter sweeps and cohorts (``docs/study.md``).

>>> from aanexo import study
>>> s = study.parse('[study]\\nscenario = "paper-smc"\\n[[grid]]\\nkey = "controller.theta"\\n'
...                 'values = [0.5, 2.0]\\n')
>>> s.n_runs, s.overrides(1)
(2, {'controller.theta': 2.0})
"""

from aanexo.study.execute import run_one, run_study
from aanexo.study.report import report
from aanexo.study.spec import Study, StudyError, load, parse

__all__ = ["Study", "StudyError", "load", "parse", "report", "run_one", "run_study"]
