"""Settings the tests that train share (importable: pytest puts tests/ on the path)."""

#: A learner that trains within seconds on ``single_leader``: small networks and memory,
#: updates from env step 500 on (shared by the tests that train).
TINY_LEARNER = [
    "leader_agent.action=direction",
    "leader_agent.memory_size=20000",
    "leader_agent.learning_starts=500",
    "leader_agent.batch_size=64",
    "leader_agent.hidden=[32, 32]",
    "train.n_worlds=8",
    "train.action_repeat=5",
    "train.episode_max_steps=200",
]
