"""Contact chatter of a discharge: status switches of the wall nodes and their one-step reversals.

At every accepted step each wall (slave) node is open, sticking or slipping
(:class:`fem.contact.ContactForces` ``active`` and ``slipping``). A *switch* is a change of a
node's status between two consecutive accepted steps; a *reversal* is a switch undone at the
next step (A → B → A), the step-to-step signature of chatter. Both are split into
open ↔ closed and stick ↔ slip, and the reversals of the ``EDGE_NODES`` wall nodes nearest the
outlet edge (the free end of the wall once the outlet is removed, where support vanishes) are
counted apart. A rezoning changes the node set: the history restarts there.

``EDGE_NODES`` = 3 is a named choice (the edge node and the next two, whose element rows shear
first), not a value from a source.
"""

from __future__ import annotations

import numpy as np

OPEN, STICK, SLIP = 0, 1, 2
EDGE_NODES = 3   # wall nodes nearest the outlet edge that count as "at the edge"
COUNTS = ("switches_open_closed", "switches_stick_slip", "reversals_open_closed",
          "reversals_stick_slip", "reversals_at_outlet_edge")


def contact_status(forces) -> np.ndarray:
    """OPEN, STICK or SLIP of every slave node of one contact evaluation."""
    return np.where(forces.active, np.where(forces.slipping, SLIP, STICK), OPEN)


def outlet_edge_s(wall) -> float | None:
    """Arc length of the outlet edge along the wall polyline (the end of the outlet plate), or
    None for a wall without an outlet part."""
    if "outlet" not in wall.parts:
        return None
    return float(wall.s_vertex[len(wall.parts) - wall.parts[::-1].index("outlet")])


def nearest(s: np.ndarray, edge_s: float) -> np.ndarray:
    """The ``EDGE_NODES`` nodes whose wall point s is nearest ``edge_s`` (a node off the wall,
    s not finite, is never one)."""
    d = np.abs(s - edge_s)
    order = np.argsort(np.where(np.isfinite(d), d, np.inf))[:EDGE_NODES]
    out = np.zeros(s.shape, bool)
    out[order[np.isfinite(d[order])]] = True
    return out


class ChatterCount:
    """Switches and reversals over the accepted steps (module docstring); ``update`` once per
    accepted step, ``restart`` when the node set changes, ``counts`` the totals."""

    def __init__(self):
        self.counts = dict.fromkeys(COUNTS, 0)
        self.restart()

    def restart(self) -> None:
        self._before = self._last = None

    def update(self, forces, edge_s: float | None) -> None:
        now = contact_status(forces)
        last, before = self._last, self._before
        self._before, self._last = last, now
        if last is None:
            return
        switched = now != last
        if not switched.any():          # most steps: nothing to count
            return
        crossed = (now == OPEN) != (last == OPEN)
        self.counts["switches_open_closed"] += int(np.count_nonzero(crossed))
        self.counts["switches_stick_slip"] += int(np.count_nonzero(switched & ~crossed))
        if before is None:
            return
        undone = switched & (now == before)
        if not undone.any():
            return
        back = (last == OPEN) != (before == OPEN)
        self.counts["reversals_open_closed"] += int(np.count_nonzero(undone & back))
        self.counts["reversals_stick_slip"] += int(np.count_nonzero(undone & ~back))
        if edge_s is not None:
            self.counts["reversals_at_outlet_edge"] += int(np.count_nonzero(
                undone & nearest(forces.s, edge_s)))
