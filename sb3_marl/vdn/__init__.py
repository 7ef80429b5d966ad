"""VDN: value decomposition networks (Q_tot = sum of per-agent Q-values) for multi-agent VecEnvs."""

from sb3_marl.vdn.policies import MlpPolicy, VDNPolicy, VDNQNetwork
from sb3_marl.vdn.vdn import VDN

__all__ = ["VDN", "MlpPolicy", "VDNPolicy", "VDNQNetwork"]
