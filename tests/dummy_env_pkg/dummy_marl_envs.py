"""A third-party env package: importing it registers an env id (for ``--env-packages``)."""

import pettingzoo

pettingzoo.register("parallel", "dummy/toy-v0", entry_point="toy_envs:ToyEnv", kwargs={"max_cycles": 8})
