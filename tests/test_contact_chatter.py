"""fem.contact_chatter: switches and one-step reversals of the wall nodes' contact status, on
hand-made status sequences (reference: the definitions of the module docstring). A discharge's
counts are checked in tests/test_rezone_discharge.py."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest

from fem.contact import RigidWall
from fem.contact_chatter import ChatterCount, nearest, outlet_edge_s


def forces(codes, s):
    codes = np.asarray(codes)
    return SimpleNamespace(active=codes > 0, slipping=codes == 2, s=np.asarray(s, float))


def test_a_status_undone_at_the_next_step_is_a_reversal_and_a_lasting_one_is_not():
    # five nodes, statuses 0 open, 1 stick, 2 slip at four accepted steps; the outlet edge
    # at s = 0: its three nearest nodes are the first, second and fourth
    s = [0.0, 1.0, 5.0, 0.9, 6.0]
    steps = ([1, 1, 0, 0, 1],
             [2, 1, 1, 1, 0],
             [1, 1, 1, 0, 1],
             [1, 2, 1, 0, 1])
    count = ChatterCount()
    for codes in steps:
        count.update(forces(codes, s), edge_s=0.0)
    assert count.counts == dict(switches_open_closed=5, switches_stick_slip=3,
                                reversals_open_closed=2, reversals_stick_slip=1,
                                reversals_at_outlet_edge=2)


def test_a_restart_forgets_the_old_node_set():
    count = ChatterCount()
    count.update(forces([1, 2], [0, 1]), None)
    count.update(forces([2, 1], [0, 1]), None)
    count.restart()
    count.update(forces([1, 1, 1], [0, 1, 2]), None)
    count.update(forces([1, 1, 1], [0, 1, 2]), None)
    assert count.counts["switches_stick_slip"] == 2
    assert count.counts["reversals_stick_slip"] == 0


def test_the_nodes_at_the_edge_are_the_nearest_on_the_wall():
    s = np.array([np.nan, 0.3, -0.1, 2.0, 0.05, np.inf])
    assert nearest(s, 0.0).tolist() == [False, True, True, False, True, False]
    assert nearest(np.array([np.nan, 0.2]), 0.0).tolist() == [False, True]


def test_the_outlet_edge_is_the_end_of_the_outlet_plate():
    wall = RigidWall([[0, 0], [0.2, 0], [1.0, 0.8]], ("outlet", "hopper"), friction=0.3,
                     penalty=1.0)
    assert outlet_edge_s(wall) == pytest.approx(0.2)
    assert outlet_edge_s(RigidWall([[0, 0], [1, 0]], ("hopper",), friction=0.3,
                                   penalty=1.0)) is None
