"""Keys of the per-step ``infos`` that the package's envs, VecEnvs and wrappers share."""

#: one flag per agent of the env: is the agent still in the game (e.g. an attacker not yet captured or scored).
#: The defense env writes it for every agent, a team view keeps its own team's flags, and
#: ``JointReplayBuffer(track_active=True)`` stores them.
AGENT_ACTIVE_KEY = "agent_active"
#: Info key of a slot whose team's actions were replaced by a scripted policy (team training's opponent mixing,
#: :meth:`~sb3_marl.vec_env.joint_stepper.JointStepper.script`): the action the env executed.
EXECUTED_ACTION_KEY = "executed_action"
