"""Progress and ETA of a cosmological run, replayed on recorded step histories."""

import json
import math
from pathlib import Path

import numpy as np
import pytest

from disph.progress import RunProgress, format_seconds

HISTORY = json.loads((Path(__file__).parent / "data" / "sb16_step_history.json").read_text())["runs"]


@pytest.mark.parametrize("scheme", sorted(HISTORY))
def test_eta_within_two_of_the_truth_after_the_first_tenth(scheme):
    times = np.array(HISTORY[scheme]["time"])
    walls = np.array(HISTORY[scheme]["wall_seconds"])
    total = walls.sum()
    progress = RunProgress(times[0], times[-1])
    elapsed, ratios, fractions = 0.0, [], []
    for k, (t, w) in enumerate(zip(times, walls, strict=True)):
        progress.add_step(t, w)
        elapsed += w
        remaining = total - elapsed
        # from 10 % of the wall time on, to the step before the last (then one step remains)
        if elapsed >= 0.1 * total and k < len(times) - 2:
            ratios.append(progress.eta_seconds() / remaining)
            fractions.append((progress.fraction(), elapsed / total))
    ratios = np.array(ratios)
    assert len(ratios) > 0.8 * len(times)
    assert 0.5 < ratios.min() and ratios.max() < 2.0, (ratios.min(), ratios.max())
    # the fraction shown tracks the fraction of the work done (z = 4 is not "94 %")
    f_shown, f_true = np.array(fractions).T
    assert np.max(np.abs(f_shown - f_true)) < 0.2  # measured 0.14
    assert progress.eta_seconds() == 0.0 and progress.fraction() == 1.0


def test_cosmic_time_beats_redshift_as_a_progress_measure():
    """At z = 4 a redshift bar reads 94 % though most of the work is to come."""
    times = np.array(HISTORY["disph"]["time"])
    walls = np.cumsum(HISTORY["disph"]["wall_seconds"])
    a = (times / times[-1]) ** (2.0 / 3.0)  # EdS
    k = np.searchsorted(-(1 / a - 1), -4.0)
    assert (63 - 4) / 63 > 0.9 and walls[k] / walls[-1] < 0.5


def test_progress_edge_cases():
    with pytest.raises(ValueError, match="t_start < t_end"):
        RunProgress(2.0, 1.0)
    progress = RunProgress(1.0, 10.0)
    assert math.isnan(progress.eta_seconds()) and progress.fraction() == 0.0
    progress.add_step(1.0, 0.1)  # no cosmic time elapsed yet: no estimate
    assert math.isnan(progress.eta_seconds())
    for t in np.exp(np.linspace(0.01, 1.0, 50)):
        progress.add_step(t, 0.1)
    # 50 steps per e-fold so far, growing at least as exp(0.3 x): 1.3 e-folds left
    expected = 50 / 0.99 * 0.1 * math.expm1(0.3 * (math.log(10.0) - 1.0)) / 0.3
    assert progress.eta_seconds() == pytest.approx(expected, rel=0.15)
    assert [format_seconds(s) for s in (42.4, 423.0, 7530.0, math.nan)] == ["42 s", "7 min 03 s", "2 h 05 min", "?"]
