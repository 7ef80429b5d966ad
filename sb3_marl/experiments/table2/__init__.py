"""
Seed 002's Table 2: rule-based attackers against learned defenders (``python -m sb3_marl.experiments table2``).

:mod:`~sb3_marl.experiments.table2.grid` (which run stands for which method), :mod:`~sb3_marl.experiments.table2.report`
(``table2.md``), :mod:`~sb3_marl.experiments.table2.plot` (the curves), :mod:`~sb3_marl.experiments.table2.seeds` and
:mod:`~sb3_marl.experiments.table2.seeds_report` (``table2_seeds.md``: the spread over training seeds),
:mod:`~sb3_marl.experiments.table2.study` (the commands ``table2`` and ``seeds``, local or distributed).
"""
