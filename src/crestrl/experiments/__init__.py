"""The studies: simulate the agent-based model, evaluate learned agents, reproduce the paper."""

from crestrl.experiments.simulate import EpisodeResult, SimulationResult, simulate

__all__ = ["EpisodeResult", "SimulationResult", "simulate"]
