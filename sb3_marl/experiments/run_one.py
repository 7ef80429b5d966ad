"""
``python -m sb3_marl.experiments.run_one ...``: the same command as ``python -m sb3_marl.experiments.core.run_one``
(:mod:`sb3_marl.experiments.core.run_one`), kept under this name for scripts that launch single runs by hand.
"""

from sb3_marl.experiments.core.run_one import main

if __name__ == "__main__":
    main()
