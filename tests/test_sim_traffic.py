"""The two CAVs meet in each of the encounter kinds, as the demand's shares ask."""

import math

import numpy as np
import pytest

pytest.importorskip("libsumo")

from coid.sim import scenes  # noqa: E402
from coid.sim.traffic import Demand, Traffic  # noqa: E402


def _first_edges(traffic, cavs):
    for _ in range(600):  # until SUMO has inserted both (a file waits for room)
        if all(traffic.alive(v) for v in cavs):
            break
        traffic.step()
    return [traffic.t.vehicle.getRoadID(v) for v in cavs], \
        [traffic.t.vehicle.getLaneIndex(v) for v in cavs], [traffic.front(v) for v in cavs]


@pytest.mark.parametrize("name,abreast", [("cross", True), ("roundabout", False)])
def test_same_arm_encounters(name, abreast):
    layout = scenes.layout(name)
    tr = Traffic(layout, 3, np.random.default_rng(3), Demand(same_share=1.0, opposite_share=0.0))
    try:
        for _ in range(3):
            cavs = tr.add_cavs()
            edges, lanes, fronts = _first_edges(tr, cavs)
            assert edges[0] == edges[1] and edges[0] in layout.fringe_in
            gap = math.hypot(fronts[0][0] - fronts[1][0], fronts[0][1] - fronts[1][1])
            if abreast:  # two lanes: side by side, a lane apart
                assert lanes[0] != lanes[1] and gap < 6.0
            else:  # one lane: one behind the other
                assert lanes[0] == lanes[1] and gap > 4.0
            for v in cavs:
                tr.t.vehicle.remove(v)
            tr.step()
    finally:
        tr.close()


def test_opposite_and_crossing_encounters():
    layout = scenes.layout("cross")
    for share, want in ((1.0, "opposite"), (0.0, "crossing")):
        tr = Traffic(layout, 5, np.random.default_rng(5),
                     Demand(same_share=0.0, opposite_share=share))
        try:
            cavs = tr.add_cavs()
            edges, _, _ = _first_edges(tr, cavs)
            dot = float(tr._heading(edges[0]) @ tr._heading(edges[1]))
            assert (dot < -0.9) if want == "opposite" else (abs(dot) < 0.1)
        finally:
            tr.close()


def test_tee_stem_has_no_opposite_arm():
    layout = scenes.layout("tee")
    tr = Traffic(layout, 7, np.random.default_rng(7), Demand(same_share=0.0, opposite_share=1.0))
    try:
        seen = set()
        for _ in range(12):
            cavs = tr.add_cavs()
            edges, _, _ = _first_edges(tr, cavs)
            dot = float(tr._heading(edges[0]) @ tr._heading(edges[1]))
            stem = "S_C" in edges
            assert (abs(dot) < 0.1) if stem else (dot < -0.9)
            seen.add(stem)
            for v in cavs:
                tr.t.vehicle.remove(v)
            tr.step()
        assert seen == {True, False}
    finally:
        tr.close()
