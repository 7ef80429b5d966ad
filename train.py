"""Train a multi-agent policy: ``python train.py --algo ppo --env mpe2/simple_spread_v3`` (rl-zoo3 flags)."""

from sb3_marl.cli.train import main

if __name__ == "__main__":
    main()
