"""Progress of a cosmological run in expected steps: fraction done, redshift, steps/s and an ETA.

Steps are spent per e-fold of cosmic time: at first a fixed number (the step ceiling is a
fraction of t, theory.md §7.2), then more and more as the cluster collapses and the block
steps deepen.  The estimate counts steps per e-fold over the last ``RECENT_EFOLDS``, lets that
count grow as exp(g ln t) with g measured over the last two ``GROWTH_EFOLDS`` windows
(bounded to [G_MIN, G_MAX]), integrates to the end time and multiplies by the mean wall
time per step.  On the recorded 2 x 16^3 histories the ETA is within a factor 2 of the truth
from 10 % of the wall time to the last step (measured: 0.51-1.83 x the truth for DISPH,
0.65-1.49 x for SSPH; tests/test_progress.py).  The constants were chosen on these two runs.
"""

from __future__ import annotations

import bisect
import math
import time as _time

RECENT_EFOLDS = 0.1
GROWTH_EFOLDS = 1.0
G_MIN = 0.3
G_MAX = 3.0


class RunProgress:
    """Feed it every step (:meth:`add_step`); ask :meth:`eta_seconds`, :meth:`fraction`.

    ``t_start``, ``t_end``: cosmic times of the run (any unit, > 0); a restarted run feeds
    its stored history first.
    """

    def __init__(self, t_start: float, t_end: float):
        if not (0 < t_start < t_end):
            raise ValueError(f"need 0 < t_start < t_end, got {t_start}, {t_end}")
        self.t_start, self.t_end = float(t_start), float(t_end)
        self._efolds: list[float] = []  # ln(t / t_start) after each step
        self.wall_seconds = 0.0

    @property
    def steps(self) -> int:
        return len(self._efolds)

    def add_step(self, time: float, wall_seconds: float) -> None:
        """Record one step ending at cosmic ``time`` that took ``wall_seconds``."""
        x = math.log(max(time, self.t_start) / self.t_start)
        self._efolds.append(max(x, self._efolds[-1]) if self._efolds else x)
        self.wall_seconds += float(wall_seconds)

    def _steps_since(self, x: float) -> int:
        return self.steps - bisect.bisect_left(self._efolds, x)

    def expected_remaining_steps(self) -> float:
        """Steps still to come (see the module docstring for the model)."""
        if not self._efolds:
            return math.nan
        x = self._efolds[-1]
        remaining = math.log(self.t_end / self.t_start) - x
        if remaining <= 0:
            return 0.0
        recent = min(RECENT_EFOLDS, x)
        if recent <= 0:
            return math.nan
        per_efold = self._steps_since(x - recent) / recent
        growth = G_MIN
        if x > 2 * GROWTH_EFOLDS:
            late = self._steps_since(x - GROWTH_EFOLDS)
            early = self._steps_since(x - 2 * GROWTH_EFOLDS) - late
            if late > 0 and early > 0:
                growth = min(max(math.log(late / early) / GROWTH_EFOLDS, G_MIN), G_MAX)
        return per_efold * math.expm1(growth * remaining) / growth

    def eta_seconds(self) -> float:
        """Expected wall time to the end [s]: remaining steps x the mean wall time per step."""
        if not self._efolds:
            return math.nan
        return self.expected_remaining_steps() * self.wall_seconds / self.steps

    def fraction(self) -> float:
        """Fraction of the expected steps done (0..1)."""
        remaining = self.expected_remaining_steps()
        if not math.isfinite(remaining):
            return 0.0
        return self.steps / (self.steps + remaining)


def format_seconds(seconds: float) -> str:
    """"42 s", "7 min 03 s", "2 h 05 min" ("?" when unknown)."""
    if not math.isfinite(seconds):
        return "?"
    seconds = max(0.0, seconds)
    if seconds < 60:
        return f"{seconds:.0f} s"
    if seconds < 3600:
        return f"{int(seconds // 60)} min {int(seconds % 60):02d} s"
    return f"{int(seconds // 3600)} h {int(seconds % 3600 // 60):02d} min"


class ProgressBar:
    """A terminal bar over the expected steps with z, step count, steps/s and the ETA (tqdm).

    ``redshift_of_time``: cosmic time -> z; ``history``: the step records (``time``,
    ``wall_seconds``) a restarted run already holds.
    """

    def __init__(self, t_start: float, t_end: float, redshift_of_time, history=()):
        from tqdm import tqdm

        self.progress = RunProgress(t_start, t_end)
        for record in history:
            self.progress.add_step(record.time, record.wall_seconds)
        self.redshift_of_time = redshift_of_time
        self._started = _time.perf_counter()
        self._steps_at_start = self.progress.steps
        self._bar = tqdm(total=1000, bar_format="{percentage:3.0f}%|{bar}| {desc}")

    def update(self, time: float, wall_seconds: float) -> None:
        """Record one step and redraw."""
        self.progress.add_step(time, wall_seconds)
        rate = (self.progress.steps - self._steps_at_start) / max(_time.perf_counter() - self._started, 1e-9)
        self._bar.n = int(1000 * self.progress.fraction())
        self._bar.set_description_str(f"z={float(self.redshift_of_time(time)):.3f} step {self.progress.steps} "
                                  f"({rate:.1f}/s) ETA {format_seconds(self.progress.eta_seconds())}")

    def close(self) -> None:
        self._bar.close()
