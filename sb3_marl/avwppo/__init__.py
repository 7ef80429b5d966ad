"""AVW-PPO: PPO with an auxiliary value head and a wind-guided reward term (seed 001)."""

from sb3_marl.avwppo.avwppo import AVWPPO
from sb3_marl.avwppo.policies import AVWPolicy, MlpPolicy, combine_values
from sb3_marl.avwppo.wind_bonus import MissingWindInfoError, WindBonusWrapper, wind_bonus

__all__ = ["AVWPPO", "AVWPolicy", "MissingWindInfoError", "MlpPolicy", "WindBonusWrapper", "combine_values", "wind_bonus"]
