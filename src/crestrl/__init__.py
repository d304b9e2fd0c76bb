"""crestrl: collective neural crest cell migration with particle dynamics and deep RL."""

__version__ = "0.1.0"

# Registers "crestrl/SingleLeader-v0" with Gymnasium; the env modules themselves load lazily.
from crestrl import envs as envs
