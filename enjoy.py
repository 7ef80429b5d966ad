"""Run a trained policy: ``python enjoy.py --algo ppo --env mpe2/simple_spread_v3 -f logs/ -n 5 [--gif out.gif]``."""

from sb3_marl.cli.enjoy import main

if __name__ == "__main__":
    main()
