"""
Experiment runners that reproduce a paper's tables (seed 002: Huang et al., multi-agent defense and attack).

``python -m sb3_marl.experiments table2 --seeds K --jobs J`` trains every (algorithm, scenario, seed) of Table 2 in
its own ``train.py``-like subprocess (:mod:`sb3_marl.experiments.run_one`), evaluates each run two ways and writes
``results/table2.md`` with the paper's values beside ours. This package imports the rest of ``sb3_marl``; nothing
in ``sb3_marl`` imports it.
"""
