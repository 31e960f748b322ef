"""The five intersections build as SUMO networks and 3D streets, with nothing standing on a lane."""

import numpy as np
import pytest

pytest.importorskip("sumolib")

from coid.sim import scenes  # noqa: E402


@pytest.mark.parametrize("name", scenes.SCENARIOS)
def test_scenario_builds(name, tmp_path):
    layout = scenes.layout(name, tmp_path)
    kinds = {lane.kind for lane in layout.lanes}
    assert {"road", "sidewalk"} <= kinds
    assert len(layout.fringe_in) >= 3 and len(layout.fringe_out) >= 3
    assert np.hypot(*layout.centre) < 20
    from coid.sim.street import Clearance, build_street

    street = build_street(layout, np.random.default_rng(0))
    assert len(street.parked) > 0 and len(street.scenery.f) > 100
    clear = Clearance(layout)
    centres = np.array([[p.x, p.y] for p in street.parked])
    assert clear(centres).min() > 1.0  # parked cars stand off the carriageway
