"""Learning via-points: the trial environment, the curriculum's stages, the agent and the learner."""
