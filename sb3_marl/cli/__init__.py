"""Command-line entry points: ``train.py``, ``enjoy.py``, ``python -m sb3_marl.evaluate``."""
