"""ground_station/planner.py: a scene in, a plan out; and `mc-gs plan`."""
import json

import pytest

from ground_station.planner import make_plan
from protocol.errors import PlanningError
from protocol.plan import parse_plan
from protocol.scene import load_scene, parse_scene

from test_scene import BASE


@pytest.mark.unit
@pytest.mark.parametrize("name", ["paper", "city_block", "large_city"])
def test_shipped_scenes_plan(name):
    s = load_scene(f"scenes/{name}.yaml")
    p = make_plan(s, time_budget_s=0.3)
    assert sorted(p.order) == [c.id for c in p.constellations]
    if name == "paper":
        assert len(p.segments) == 8 and p.planner.optimal
    if name == "large_city":
        assert len(p.constellations) >= 300
    again = parse_plan(json.loads(p.to_json()))
    assert again.order == p.order


@pytest.mark.unit
@pytest.mark.parametrize("change, needle", [
    ({"views": 3, "start": [[0, 0], [0, 5], [0, 10]]}, "views: 3"),
    ({"start": [[0, 0], [0, 5], [5, 0], [5, 5]]}, "start: 4 UAVs make 2 teams"),
    ({"battery": {"endurance_s": 600}}, "battery: sorties are not planned yet"),
])
def test_what_the_planner_does_not_do_yet_is_a_clear_error(change, needle):
    with pytest.raises(PlanningError, match="the planner does not do yet") as err:
        make_plan(parse_scene({**BASE, **change}))
    assert needle in str(err.value)
