"""How many samples the next tick plans with, so that planning fits the tick's budget.

The planner's step time grows with its samples K (`MPPIPlanner.step(samples=)`); on a busy
robot computer one tick can take twice its quiet time. Rather than keep missing the deadline
(which the watchdog answers with a hold), the hub plans the next tick with fewer samples once
ticks run over their budget in a row, down to `least`, and comes back up as the step gets
faster: a late tick degrades the plan, not the
robot's motion. The choice rides in the tick's snapshot and its recorded `tick` event, so
`xrdt replay` plans every tick with the same K.
"""

from __future__ import annotations

import math


class SampleBudget:
    """most: the planner's K; least: the fewest samples to plan with (at least its structured
    rows and a few noisy ones); budget_ms: the planning time to fit in; quantum: K is a multiple
    of it (fewer distinct shapes); patience: over-budget ticks in a row before K is cut, so that
    a one-off slow tick (a new goal's shortest-path field, a world rebuild) changes nothing."""

    def __init__(
        self, most: int, least: int, budget_ms: float, quantum: int = 32, patience: int = 2
    ) -> None:
        if not 1 <= least <= most:
            raise ValueError(f"need 1 <= least <= most, got least {least}, most {most}")
        if not budget_ms > 0:
            raise ValueError(f"budget_ms must be > 0, got {budget_ms}")
        self.most, self.least, self.budget_ms, self.quantum = most, least, budget_ms, quantum
        self.patience = patience
        self.samples = most
        self._per_sample: float | None = None  # ms per sample, smoothed
        self._over = 0  # over-budget ticks in a row

    def observe(self, samples: int, ms: float) -> int:
        """A tick planned with `samples` in `ms` (its compute time): the samples of the next."""
        if samples <= 0 or not math.isfinite(ms) or ms < 0:
            return self.samples
        rate = ms / samples  # includes the fixed part: conservative for fewer samples
        if ms > self.budget_ms:
            self._over += 1
            if self._over < self.patience:
                return self.samples  # one slow tick: wait and see
            self._per_sample = max(rate, self._per_sample or 0.0)  # sustained: fit the next
        else:
            self._over = 0
            self._per_sample = rate if self._per_sample is None else 0.5 * (self._per_sample + rate)
        fit = self.budget_ms / max(self._per_sample, 1e-9)
        k = min(fit, 1.5 * self.samples)  # grow back gradually
        k = int(k // self.quantum) * self.quantum
        self.samples = max(self.least, min(self.most, k))
        return self.samples
