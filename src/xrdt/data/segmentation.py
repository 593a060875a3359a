"""The semantic classes of a headset's segmentation maps (`/headset/segmentation`), shared by the
simulated renderer (`sim/sensing.py`), the real-video adapter (`prediction/atlas/vision.py`) and
ATLAS's scene autoencoder (`SceneAutoencoder.one_hot`).

Class 6, `ROBOT`, came with the sessions that have a robot in them; maps from before it use
0..5, and a scene autoencoder trained on six classes sees a robot as an obstacle."""

from __future__ import annotations

FLOOR, WALL, OBSTACLE, PERSON, DOOR, CEILING, ROBOT = range(7)
NAMES = ("floor", "wall", "obstacle", "person", "door", "ceiling", "robot")
CLASSES = len(NAMES)
