"""The robots' domain: scenarios, the cost evaluator, the trajectory problem, Monte-Carlo validation, the
perturbed (unscented) and refined plans, the instance families and their best-known costs.

Its modules:

- :mod:`~globalcoop.robots.scenario`: scenario files, the paper's cases, guesses;
- :mod:`~globalcoop.robots.evaluator`: :class:`CostEvaluator`, the only place ``ln det P_m`` is computed;
- :mod:`~globalcoop.robots.problem`: :class:`TrajectoryProblem`, a scenario as a :class:`~globalcoop.BatchProblem`;
- :mod:`~globalcoop.robots.montecarlo`: :func:`validate`, the noisy check of a plan;
- :mod:`~globalcoop.robots.perturbed`, :mod:`~globalcoop.robots.refine`: plans robust to the input noise;
- :mod:`~globalcoop.robots.testbed`, :mod:`~globalcoop.robots.targets`: the families and best-known costs.

The former paths (``globalcoop.scenario`` and the others) still import, with a ``DeprecationWarning``.
"""

from . import guesses as _guesses  # noqa: F401  (registers the built-in guesses wherever a scenario is used)
