import json

from sim.homes import generate_home
from sim.homespec import HomeSpec, HomeSpecError

import pytest


@pytest.fixture(scope="module")
def home_text():
    return generate_home(11).to_json()


@pytest.fixture
def home_json(home_text):
    return json.loads(home_text)


def _error(data) -> str:
    with pytest.raises(HomeSpecError) as info:
        HomeSpec.from_json(json.dumps(data))
    return str(info.value)


def test_unknown_class_is_named(home_json):
    home_json["receptacles"][2]["cls"] = "Tabel"
    assert _error(home_json).startswith("home.receptacles[2].cls: unknown receptacle class 'Tabel'")


def test_unknown_object_class_is_named(home_json):
    home_json["objects"][0]["cls"] = "Unicorn"
    assert "home.objects[0].cls: unknown object class 'Unicorn'" in _error(home_json)


def test_receptacle_outside_the_bound(home_json):
    home_json["receptacles"][1]["box"][0] = 40.0
    assert _error(home_json).startswith("home.receptacles[1].box:") and "outside the bound" in _error(home_json)


def test_overlapping_furniture(home_json):
    recs = home_json["receptacles"]
    floor = [r for r in recs if r["parent"] == -1]
    floor[1]["box"] = list(floor[0]["box"])
    message = _error(home_json)
    assert f"home.receptacles[{floor[1]['index']}].box: overlaps receptacles[{floor[0]['index']}]" in message


def test_missing_field(home_json):
    del home_json["doors"][0]["width"]
    assert _error(home_json) == "home.doors[0].width: missing field"


def test_wrong_type_is_named(home_json):
    home_json["rooms"][0]["rects"][0][1] = "north"
    assert _error(home_json).startswith("home.rooms[0].rects[0][1]: expected a finite number")


def test_not_json():
    with pytest.raises(HomeSpecError, match="not a HomeSpec JSON file"):
        HomeSpec.from_json("{rooms: [")
