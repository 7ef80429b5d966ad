"""
Seed 001: odor source localization (``python -m sb3_marl.experiments osl``), the AVW-PPO ablation beside the
heuristics, and the calibration of the large rooms with the heuristics (``... osl_calibration``).
"""
