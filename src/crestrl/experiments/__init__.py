"""Experiments compose the world, policies and output: simulate, train, evaluate, bench."""

from crestrl.experiments.simulate import EpisodeResult, SimulationResult, simulate

__all__ = ["EpisodeResult", "SimulationResult", "simulate"]
