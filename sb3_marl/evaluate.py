"""``python -m sb3_marl.evaluate --env ENV --policy random|PATH.zip -n 1000 --seed 0 [--json]``."""

from sb3_marl.cli.evaluate import main

if __name__ == "__main__":
    main()
