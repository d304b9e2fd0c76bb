"""crestrl: collective neural crest cell migration with particle dynamics and deep RL."""

__version__ = "0.1.0"
