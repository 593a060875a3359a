"""A small sweep over a short scenario, shared by the sweep and executor tests."""

import json
from pathlib import Path

from xrdt.experiments.sweeps import SweepConfig

SHORT = str(Path(__file__).parents[1] / "fixtures" / "scenarios" / "short_corridor.yaml")


def small_sweep(**over) -> SweepConfig:
    data = {
        "grid": {
            "scenario": [SHORT],
            "method": ["vanilla", "ha-mppi"],
            "peds": [1],
            "samples": [64],
        },
        "trials": 2,
        **over,
    }
    return SweepConfig.model_validate(data)


def _strip(rows) -> str:
    """Rows without their timings, as canonical JSON (NaN compares equal to itself there)."""
    drop = ("wall_s", "plan_ms_median", "calibration")
    keep = [{k: v for k, v in r.items() if k not in drop} for r in rows]
    return json.dumps(keep, sort_keys=True, default=float)
