"""Simulation: closed-loop episodes of a planner among people, their metrics and figures."""

from xrdt.sim.episode import EpisodeResult, Snapshot, run_episode
from xrdt.sim.scripted import ScriptedPedestrians

__all__ = ["EpisodeResult", "ScriptedPedestrians", "Snapshot", "run_episode"]
