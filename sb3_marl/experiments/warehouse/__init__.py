"""Seed 000: AGV path planning in a smart warehouse (``python -m sb3_marl.experiments warehouse``)."""
