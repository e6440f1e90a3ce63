"""The :class:`Problem` record every idealised test problem returns (see :mod:`disph.ics.problems`)."""

from __future__ import annotations

from dataclasses import dataclass, field

from ..particles import ParticleSet


@dataclass
class Problem:
    """Particles plus the run settings a test problem prescribes."""

    name: str
    gas: ParticleSet
    dim: int
    gamma: float
    t_end: float
    periodic: bool = False
    box_size: tuple = (0.0, 0.0, 0.0)
    dm: ParticleSet | None = None
    gravitational_constant: float = 0.0
    description: str = ""
    extra: dict = field(default_factory=dict)
