"""Physics and action conventions shared by the package's particle envs (seeds 000 and 002)."""

from envs.core.actions import ACTION_NAMES, from_mpe2_continuous, from_openai_mpe, simplex_to_force, to_mpe2_continuous
from envs.core.physics import ParticlePhysics, clamp_to_walls, contact_force

__all__ = [
    "ACTION_NAMES",
    "ParticlePhysics",
    "clamp_to_walls",
    "contact_force",
    "from_mpe2_continuous",
    "from_openai_mpe",
    "simplex_to_force",
    "to_mpe2_continuous",
]
