from sim import catalog
from sim.floorplan import ROOM_SPECS
from sim.freespace import approach_points, reachable_receptacles
from sim.homes import generate_home, main
from sim.homespec import BOUND_MAX, BOUND_MIN, MAX_OBJECTS, MAX_TOKENS, HomeSpec, boxes_overlap, is_compatible, validate
from sim.raster import footprint

import numpy as np
import pytest

from robots.planner import OccupancyGrid

SEEDS = range(40)


@pytest.fixture(scope="module")
def homes():
    return [generate_home(seed) for seed in SEEDS]


def test_same_seed_same_json_and_round_trip(homes):
    again = generate_home(3)
    assert again.to_json() == homes[3].to_json()
    for home in homes[:10]:
        assert HomeSpec.from_json(home.to_json()) == home
        assert HomeSpec.from_json(home.to_json()).to_json() == home.to_json()
    assert homes[3].to_json() != homes[4].to_json()


def test_homes_are_valid_and_inside_the_bound(homes):
    for home in homes:
        validate(home)
        for rec in home.receptacles:
            x0, y0, x1, y1 = footprint(rec.box)
            assert BOUND_MIN <= x0 and x1 <= BOUND_MAX and BOUND_MIN <= y0 and y1 <= BOUND_MAX


def test_no_furniture_interpenetrates(homes):
    for home in homes:
        recs = home.receptacles
        for i in range(len(recs)):
            for j in range(i + 1, len(recs)):
                assert not boxes_overlap(recs[i].box, recs[j].box), (home.seed, i, j)


def test_small_receptacles_stand_on_their_parent(homes):
    seen = 0
    for home in homes:
        for rec in home.receptacles:
            if rec.cls in catalog.SMALL_RECEPTACLES:
                seen += 1
                parent = home.receptacles[rec.parent]
                assert parent.parent == -1
                bottom = rec.box[2] - rec.box[5] / 2
                assert bottom == pytest.approx(parent.surface[4], abs=1e-3)
                x0, y0, x1, y1 = footprint(rec.box)
                sx0, sy0, sx1, sy1, _ = parent.surface
                assert sx0 - 1e-6 <= x0 and x1 <= sx1 + 1e-6 and sy0 - 1e-6 <= y0 and y1 <= sy1 + 1e-6
    assert seen > 0


def test_every_receptacle_front_reachable_from_every_other(homes):
    for home in homes:
        grid = OccupancyGrid.from_home(home)
        assert reachable_receptacles(home, grid).all(), home.seed
        # Independently: a geodesic path exists between the fronts of two far-apart pieces.
        floor = [r for r in home.receptacles if r.parent == -1]
        starts = [next(p for p in approach_points(r) if grid.is_free(p)) for r in (floor[0], floor[-1])]
        path = grid.shortest_path(starts[0], starts[1])
        assert path is not None and len(path) >= 1


def test_every_object_has_two_compatible_receptacles(homes):
    for home in homes:
        # As many as the 32 tokens leave, at most 15, fewer only when too few classes fit this home.
        # A class with two compatible receptacles even at 1.1x its median size (the largest jitter) is
        # always a candidate; one without them even at 0.9x never is (fitting is monotone in size).
        cap = min(MAX_OBJECTS, MAX_TOKENS - len(home.receptacles))

        def fitting(scale):
            return sum(
                sum(
                    is_compatible(home, cls, tuple(scale * v for v in catalog.OBJECT_SIZES[cls]), r)
                    for r in home.receptacles
                )
                >= 2
                for cls in catalog.OBJECT_CLASSES
            )

        assert min(cap, fitting(1.1)) <= len(home.objects) <= min(cap, fitting(0.9)), home.seed
        assert len(home.objects) >= 1, home.seed
        assert len({o.cls for o in home.objects}) == len(home.objects)
        for obj in home.objects:
            assert len(home.compatible_receptacles(obj.cls)) >= 2


def test_room_counts_and_types_follow_the_specs(homes):
    counts = {len(h.rooms) for h in homes}
    # ProcTHOR's specs span 1 to 10 rooms; the fixture's homes must reach both ends of that range.
    assert min(counts) == 1 and 8 <= max(counts) <= 10
    specs = {tuple(sorted(types)) for _, _, types in ROOM_SPECS}
    for home in homes:
        types = [r.type for r in home.rooms]
        assert tuple(sorted(types)) in specs, (home.seed, types)  # exactly one spec's rooms, none lost
        assert set(types) <= set(catalog.ROOM_TYPES)
        exterior = [d for d in home.doors if d.kind == "exterior"]
        assert len(exterior) == 1
    areas = [h.area for h in homes]
    assert 40 < np.median(areas) < 150


def test_doors_connect_all_rooms(homes):
    for home in homes:
        links = {tuple(sorted(d.rooms)) for d in home.doors if d.kind != "exterior"}
        reached, frontier = {0}, [0]
        while frontier:
            room = frontier.pop()
            for a, b in links:
                for u, v in ((a, b), (b, a)):
                    if u == room and v not in reached:
                        reached.add(v)
                        frontier.append(v)
        assert reached == set(range(len(home.rooms))), home.seed


def test_cli_writes_json_and_plan(tmp_path, capsys):
    assert (
        main(["--seed", "5", "--json", str(tmp_path / "h.json"), "--png", str(tmp_path / "h.png"), "--no-render"]) == 0
    )
    assert HomeSpec.load(tmp_path / "h.json") == generate_home(5)
    assert (tmp_path / "h.png").stat().st_size > 10_000
    assert main(["--check", str(tmp_path / "h.json")]) == 0
    assert "valid HomeSpec" in capsys.readouterr().out


def test_cli_check_reports_one_line_errors(tmp_path, capsys):
    bad = tmp_path / "bad.json"
    bad.write_text("this is not json")
    assert main(["--check", str(bad)]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("error: ") and "\n" not in err and "not a HomeSpec JSON file" in err
    assert main(["--check", str(tmp_path / "missing.json")]) == 2
    assert "no such file" in capsys.readouterr().err
    binary = tmp_path / "bin.json"
    binary.write_bytes(b"\xff\xfe\x00\x01")
    assert main(["--check", str(binary)]) == 2
