"""``python -m sb3_marl.experiments``: see :mod:`sb3_marl.experiments.cli`."""

from sb3_marl.experiments.cli import main

if __name__ == "__main__":
    raise SystemExit(main())
