"""
Seed 002's Table 3: learned attackers against learned defenders (``python -m sb3_marl.experiments table3``), and the
studies around it: ``crossplay`` (the teams against other opponents), ``evasion`` (scripted evasive attackers),
``clone_fit`` (the cloned attackers before learning), ``reevaluate`` (another deterministic action) and the
attacker diagnosis (``python -m sb3_marl.experiments.table3.attacker_diagnosis``).
"""
