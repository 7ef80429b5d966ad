"""
What every study shares: the grid (:mod:`~sb3_marl.experiments.core.grid`), the runner of its runs
(:mod:`~sb3_marl.experiments.core.runner`, one subprocess per run), the run of one model
(:mod:`~sb3_marl.experiments.core.run_one`), the distributed backends, the training metrics, the byte-stable figures and
the :class:`~sb3_marl.experiments.core.study.Study` template each study's command is an instance of.
"""
