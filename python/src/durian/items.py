"""What a run is made of, as Python objects: the same for a log and the bus.

A stream (`Log.items()`, `durian.live(...)`) yields `Observables`, `Frame`,
`Gap` (live only: items this reader missed) and, last, `End`. Field names
are those of the `.proto` messages (see the guide's model chapter, docs/src/model.md, for
their meaning and units).
"""

from __future__ import annotations

from dataclasses import dataclass

from .schema import Record


class RunInfo(Record):
    """The run's parameters (`durian.v1.RunInfo`); `radii` is a numpy array."""


class Frame(Record):
    """One snapshot: scalars (step, time, strain, tilt, lx, ly, shear_rate,
    sigma_*, energy, dissipation, run_id, drag) and per-particle numpy arrays
    x, y, vx, vy, ux, uy, radius in particle order."""

    @property
    def n(self) -> int:
        return len(self.x)


class Observables(Record):
    """The per-step scalars (`durian.v1.Observables`)."""


class End(Record):
    """Why and where the run stopped (`durian.v1.RunEnd`)."""


@dataclass(frozen=True)
class Gap:
    """`count` items of `stream` ("observables" or "frames") that a live
    reader never got, between strains `after` and `before`: it fell behind
    past the simulator's wait limit, so what it computes is partial."""

    stream: str
    count: int
    after: float
    before: float
