"""
Experiment runners that reproduce the papers' tables and figures: ``python -m sb3_marl.experiments <study> ...``.

:mod:`~sb3_marl.experiments.core` holds what every study shares (the grid, the runner of its runs, one subprocess per
run, the distributed backends, the metrics, the figures and the :class:`~sb3_marl.experiments.core.study.Study`
template); each study is a package on that template: :mod:`~sb3_marl.experiments.table2`,
:mod:`~sb3_marl.experiments.table3`, :mod:`~sb3_marl.experiments.osl`, :mod:`~sb3_marl.experiments.warehouse`. This
package imports the rest of ``sb3_marl``; nothing in ``sb3_marl`` imports it.
"""
