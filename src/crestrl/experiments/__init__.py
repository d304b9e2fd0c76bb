"""Experiments compose the world, policies and output: simulate, (later) train, evaluate."""

from crestrl.experiments.simulate import EpisodeResult, SimulationResult, simulate

__all__ = ["EpisodeResult", "SimulationResult", "simulate"]
