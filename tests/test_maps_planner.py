
import pytest
import yaml
from hypothesis import given, settings, strategies as st

from groundstation.cli import main
from groundstation.maps import SHIPPED_MAPS, MapError, load_map, parse_map
from groundstation.planner import NoRouteError, plan

GOOD = {
    "name": "t", "cruise_height": 1.0,
    "places": [{"id": "dock", "xy": [0, 0], "aliases": ["home"]},
               {"id": "junction", "xy": [10, 0]},
               {"id": "room235", "xy": [10, 6], "aliases": ["room 235", "Stefan's office"]}],
    "corridors": [{"between": ["dock", "junction"], "width": 2.0},
                  {"between": ["junction", "room235"], "width": 1.5}],
}


def variant(**changes):
    doc = yaml.safe_load(yaml.safe_dump(GOOD))
    for path, value in changes.items():
        target = doc
        keys = path.split("__")
        for k in keys[:-1]:
            target = target[int(k)] if k.isdigit() else target[k]
        last = keys[-1]
        target[int(last) if last.isdigit() else last] = value
    return doc


def test_shipped_maps_load_and_every_place_is_reachable():
    files = sorted(SHIPPED_MAPS.glob("*.yaml"))
    assert {f.stem for f in files} >= {"lab", "ring", "office"}
    for f in files:
        m = load_map(f)
        for p in m.places[1:]:
            route = plan(m, p.id)
            assert route.places[0] == m.start and route.places[-1] == p
    assert len(load_map("maps/office.yaml").places) >= 20
    assert load_map("lab.yaml").place("Stefan's office").id == "room235"


@pytest.mark.parametrize("name", ["room235", "Room 235", "ROOM-235", "stefans office",
                                  "Stefan's Office"])
def test_names_resolve_by_id_or_alias_any_case(name):
    assert parse_map(GOOD).place(name).id == "room235"


def test_unknown_place_suggests():
    with pytest.raises(MapError, match=r"did you mean 'room 235'"):
        parse_map(GOOD).place("rom 235")


def test_route_legs_and_length():
    route = plan(parse_map(GOOD), "stefan's office", "home")
    assert [p.id for p in route.places] == ["dock", "junction", "room235"]
    assert route.length == pytest.approx(16.0)
    assert [leg.width for leg in route.legs] == [2.0, 1.5]


def test_ring_prefers_the_shorter_of_competing_routes():
    m = load_map(SHIPPED_MAPS / "ring.yaml")
    assert [p.id for p in plan(m, "lab").places] == ["lobby", "south", "north", "northeast"]
    assert [p.id for p in plan(m, "east", "west").places][1] in ("north", "lobby")


def test_no_route_is_reported():
    doc = variant()
    doc["places"].append({"id": "island", "xy": [30, 30]})
    doc["rooms"] = [{"around": "island", "size": [3, 3]}]
    with pytest.raises(NoRouteError, match="no corridor connects 'dock' to 'island'"):
        plan(parse_map(doc), "island")


@pytest.mark.parametrize("doc, message", [
    (variant(corridors__0__between=["dock", "junctoin"]), r"corridors\[0\]\.between: unknown place 'junctoin' \(did you mean 'junction'\?\)"),
    (variant(corridors__0__width=0), r"corridors\[0\]\.width: must be more than 0"),
    (variant(corridors__1__width=-1.5), r"corridors\[1\]\.width: must be more than 0"),
    (variant(places__1__id="dock"), r"places\[1\]: .*dock"),
    (variant(places__1__aliases=["HOME"]), r"places\[1\]: the name 'HOME' is already used by place 'dock'"),
    (variant(places=GOOD["places"] + [{"id": "attic", "xy": [40, 40]}]), r"places\[3\]: 'attic' at \[40.0, 40.0\] is outside every corridor"),
    (variant(cruise_height=5.0), r"cruise_height: .* below the ceiling"),
    (variant(places=[]), r"places: expected a non-empty list"),
    (variant(corridors__0={"between": ["dock", "junction"], "width": 2, "color": "red"}), r"unknown key 'color'"),
    (["not", "a", "map"], r"top level: expected a mapping"),
])
def test_bad_maps_name_entry_and_fix(doc, message):
    with pytest.raises(MapError, match=message) as info:
        parse_map(doc, "bad.yaml")
    assert str(info.value).startswith("bad.yaml: ") and "\n" not in str(info.value)


def test_bad_files(tmp_path):
    with pytest.raises(MapError, match="no such map file"):
        load_map(tmp_path / "missing.yaml")
    f = tmp_path / "broken.yaml"
    f.write_text("name: x\nplaces: [\n")
    with pytest.raises(MapError, match=r"broken.yaml: line \d+: not valid YAML"):
        load_map(f)
    f.write_text("!!python/object/apply:os.system ['echo hi']\n")
    with pytest.raises(MapError):
        load_map(f)  # safe_load refuses to build Python objects


json_like = st.recursive(
    st.none() | st.booleans() | st.integers(-5, 50) | st.floats(-1e3, 1e3) | st.text(max_size=6),
    lambda kids: st.lists(kids, max_size=4) | st.dictionaries(
        st.sampled_from(["name", "cruise_height", "places", "corridors", "id", "xy", "between",
                         "width", "rooms", "around", "size", "aliases", "people", "path",
                         "speed", "obstacles", "box", "min", "max", "height"]), kids, max_size=5),
    max_leaves=25)


@settings(max_examples=300, deadline=None, derandomize=True)
@given(json_like)
def test_any_structure_is_a_map_or_a_one_line_map_error(doc):
    try:
        parse_map(doc, "fuzz.yaml")
    except MapError as e:
        assert "\n" not in str(e) and str(e).startswith("fuzz.yaml: ")


@settings(max_examples=100, deadline=None, derandomize=True)
@given(st.sampled_from(["places", "corridors"]), st.integers(0, 2), st.sampled_from(
    ["id", "xy", "between", "width", "aliases"]), json_like)
def test_mutated_good_map_never_raises_anything_but_map_error(section, index, key, value):
    doc = variant()
    items = doc[section]
    if index < len(items):
        items[index][key] = value
    try:
        parse_map(doc, "fuzz.yaml")
    except MapError as e:
        assert "\n" not in str(e)


def test_route_command(capsys):
    assert main(["route", "--to", "Stefan's office"]) == 0
    out = capsys.readouterr().out
    assert "dock -> room235, 4 legs, 20.0 m" in out and "leg 4: junction -> room235" in out
    assert main(["route", "--to", "rom235"]) == 2
    assert "did you mean 'room 235'" in capsys.readouterr().err


# ---------------------------------------------------------------------- generated maps
@pytest.mark.parametrize("seed,places", [(1, 6), (2, 16), (3, 40)])
def test_generated_maps_are_valid_connected_and_seeded(seed, places, tmp_path):
    import networkx as nx

    from groundstation import cli
    from groundstation.mapgen import generate, generated_map
    from groundstation.planner import graph
    m = generated_map(seed, places)
    assert abs(len(m.places) - places) <= max(2, places // 5)
    assert nx.is_connected(graph(m))
    assert generate(seed, places) == generate(seed, places)
    assert generate(seed, places) != generate(seed + 1, places)
    widths = {c.width for c in m.corridors}
    assert min(widths) >= 1.2 and 2.4 <= m.ceiling <= 3.4
    out = tmp_path / "g.yaml"
    assert cli.main(["map", "generate", "--seed", str(seed), "--places", str(places),
                     "--out", str(out)]) == 0
    assert load_map(out).places == m.places


def test_a_generated_building_renders_and_its_walls_enclose_its_corridors():
    from groundstation.mapgen import generated_map
    from groundstation.sim.world import MapWorld
    m = generated_map(7)
    w = MapWorld(m, 7, people=[])
    try:
        for c in m.corridors:
            mid = [(a + b) / 2 for a, b in zip(*c.ends)]
            assert w.collision(mid[0], mid[1], 1.0) is None
            left, centre, right = w.window_distances(mid[0], mid[1], 1.0, 0.0)
            assert 0 < min(left, centre, right) < 30  # a wall somewhere in view
        assert w.render(*m.places[0].xy, 1.0, 0.0).shape == (160, 256, 3)
    finally:
        w.close()


def test_routes_are_networkx_shortest_paths_on_generated_buildings():
    import networkx as nx
    import numpy as np

    from groundstation.mapgen import generated_map
    from groundstation.planner import graph
    for seed in range(4):
        m = generated_map(seed, 60)
        g = graph(m)
        rng = np.random.default_rng(seed)
        for _ in range(10):
            a, b = (m.places[i].id for i in rng.choice(len(m.places), 2, replace=False))
            want = nx.dijkstra_path_length(g, a, b, weight="weight")
            assert plan(m, b, a, g).length == pytest.approx(want, rel=1e-12)


def test_map_generate_to_an_unwritable_place_is_one_line(tmp_path, capsys):
    from groundstation import cli
    assert cli.main(["map", "generate", "--out", str(tmp_path / "no" / "such" / "m.yaml")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "cannot write the map" in err


def test_generated_halls_have_the_widths_asked_for(tmp_path):
    from groundstation import cli
    from groundstation.mapgen import generate
    doc = generate(3, 10, widths=(4.0, 7.0))
    assert all(4.0 <= c["width"] <= 7.0 for c in doc["corridors"])
    assert "--widths 4 7" in doc["description"]
    assert cli.main(["map", "generate", "--out", str(tmp_path / "h.yaml"), "--widths", "4", "7"]) == 0
    assert load_map(tmp_path / "h.yaml").corridors[0].width >= 4.0
    assert cli.main(["map", "generate", "--out", str(tmp_path / "x.yaml"), "--widths", "5", "3"]) == 2
    assert not (tmp_path / "x.yaml").exists()


def test_clearance_is_the_distance_to_the_nearest_wall_and_agrees_with_is_free():
    import numpy as np
    m = load_map("lab.yaml")
    c = m.corridors[0]
    (x0, y0), (x1, y1) = c.ends
    mid = ((x0 + x1) / 2, (y0 + y1) / 2)
    assert m.clearance(*mid) == pytest.approx(c.width / 2, abs=1e-6) or \
        m.clearance(*mid) > c.width / 2  # deeper in a room or a crossing corridor
    rng = np.random.default_rng(0)
    lo_x, lo_y, hi_x, hi_y = m.bounds()
    for x, y in zip(rng.uniform(lo_x, hi_x, 300), rng.uniform(lo_y, hi_y, 300)):
        for margin in (0.0, 0.25):
            assert m.is_free(x, y, margin) == (m.clearance(x, y) >= margin)
    # Many points at once (the follower's lines of sight): the same numbers, to the bit.
    for path in ("lab.yaml", "ring.yaml", "office.yaml"):
        m = load_map(path)
        lo_x, lo_y, hi_x, hi_y = m.bounds()
        xs, ys = rng.uniform(lo_x - 1, hi_x + 1, 500), rng.uniform(lo_y - 1, hi_y + 1, 500)
        assert list(m.clearances(xs, ys)) == [m.clearance(x, y) for x, y in zip(xs, ys)]


def test_wall_distance_is_the_floors_own_where_corridors_meet():
    """A corridor off a straight one at 40°: ``clearance`` (each corridor's own walls)
    puts walls across the junction's floor; ``wall_distance`` is the distance to the edge of
    the floor as a whole, checked against that edge sampled every centimetre."""
    import numpy as np
    doc = {"name": "y", "cruise_height": 1.0,
           "places": [{"id": "a", "xy": [0, 0]}, {"id": "b", "xy": [10, 0]},
                      {"id": "c", "xy": [4, 5]}],
           "corridors": [{"between": ["a", "b"], "width": 3.0},
                         {"between": ["b", "c"], "width": 2.0}]}
    m = parse_map(doc)
    edge = []
    for f in m.corridors:
        x0, y0, ux, uy = f.axis
        h = f.width / 2
        for s in np.arange(-h, f.length + h, 0.01):
            for a in (-h, h):  # both sides, then both ends
                edge.append((x0 + s * ux - a * uy, y0 + s * uy + a * ux))
        for a in np.arange(-h, h, 0.01):
            for s in (-h, f.length + h):
                edge.append((x0 + s * ux - a * uy, y0 + s * uy + a * ux))
    edge = np.array(edge)
    # An edge of one corridor inside the other is open floor, not a wall.
    edge = edge[m.clearances(edge[:, 0], edge[:, 1]) < 0.005]
    rng = np.random.default_rng(3)
    xs, ys = rng.uniform(-2, 12, 4000), rng.uniform(-2, 7, 4000)
    inside = m.clearances(xs, ys) > 0
    xs, ys = xs[inside][:300], ys[inside][:300]
    truth = np.hypot(xs[:, None] - edge[None, :, 0], ys[:, None] - edge[None, :, 1]).min(axis=1)
    got = np.array([m.wall_distance(x, y) for x, y in zip(xs, ys)])
    assert np.abs(got - truth).max() < 0.035
    lower = m.clearances(xs, ys)
    assert (got > lower - 0.035).all() and (got > lower + 0.3).any()  # the junction opened
    # In the junction, near both corridors' side walls, each inside the other: they say
    # 0.5 m; the floor is open for 1.4 m.
    assert m.clearance(8.0, 1.0) < 0.51 and m.wall_distance(8.0, 1.0) > 1.4
    assert m.wall_distance(-5.0, 0.0) == pytest.approx(-3.5, abs=0.03)  # off the floor
    assert m.wall_distance(0.0, 1.6) < 0


# ---------------------------------------------------------------------- map check
FLAWED = {
    "name": "flawed", "cruise_height": 1.0,
    "places": [{"id": "a", "xy": [0, 0]}, {"id": "b", "xy": [10, 0]},
               {"id": "mid", "xy": [5, 0]},               # on a–b, not one of its ends
               {"id": "c", "xy": [7, -4]}, {"id": "d", "xy": [7, 4]},   # c–d crosses a–b
               {"id": "e", "xy": [30, 0]}, {"id": "f", "xy": [34, 0]}],  # an island
    "corridors": [{"between": ["a", "b"], "width": 2.0},
                  {"between": ["c", "d"], "width": 1.0},
                  {"between": ["e", "f"], "width": 2.0},
                  {"between": ["a", "c"], "width": 1.4},
                  {"between": ["mid", "a"], "width": 1.4}],
    "obstacles": [{"box": {"min": [2.0, -0.9], "max": [2.6, 0.8]}, "height": 1.5},  # 0.2 m left
                  {"box": {"min": [9.8, 0.1], "max": [10.1, 0.4]}, "height": 1.5},  # at b
                  {"box": {"min": [3.5, 0.3], "max": [3.9, 0.9]}, "height": 0.5}],  # low
}


def test_map_check_finds_what_only_shows_in_the_air():
    from groundstation.mapcheck import check
    found = check(parse_map(FLAWED))
    problems = [f.text for f in found if f.problem]
    notes = [f.text for f in found if not f.problem]
    assert len(problems) == 5, problems
    assert problems[0].startswith("places e, f: no corridor joins them to 'a'")
    assert any("corridors[0] (a–b) and corridors[1] (c–d) cross at (7.0, 0.0)" in t
               for t in problems)
    assert any("corridors[0] (a–b) runs through place 'mid'" in t for t in problems)
    assert any(t.startswith("obstacles[0]: leaves 0.20 m free") for t in problems)
    assert any(t.startswith("obstacles[1]: within 0.3 m of place 'b'") for t in problems)
    assert len(notes) == 2
    assert any(t.startswith("obstacles[2]: 0.5 m high") for t in notes)
    assert any(t.startswith("corridors[1] (c–d): 1 m wide, under 1.2 m") for t in notes)
    assert all(f.at is not None for f in found)
    # Mended, each finding goes: the island joined, the crossing a place, mid an end of
    # both halves of a–b, the boxes moved to a wall.
    fixed = yaml.safe_load(yaml.safe_dump(FLAWED))
    fixed["places"].append({"id": "x", "xy": [7, 0]})
    fixed["corridors"] = [{"between": p, "width": w} for p, w in (
        (["a", "mid"], 2.0), (["mid", "x"], 2.0), (["x", "b"], 2.0), (["c", "x"], 1.4),
        (["x", "d"], 1.4), (["b", "e"], 2.0), (["e", "f"], 2.0), (["a", "c"], 1.4))]
    fixed["obstacles"] = [{"box": {"min": [2.0, -0.9], "max": [2.6, -0.4]}, "height": 1.5}]
    assert check(parse_map(fixed)) == []


def test_map_check_passes_the_shipped_and_generated_maps():
    from groundstation.mapcheck import check
    from groundstation.mapgen import generated_map
    for path in sorted(SHIPPED_MAPS.glob("*.yaml")):
        assert check(load_map(path)) == [], path
    for seed in range(6):
        assert check(generated_map(seed)) == [], seed


def test_map_check_command_exits_2_on_a_problem_and_draws_the_map(tmp_path, capsys):
    import json

    import cv2
    path = tmp_path / "flawed.yaml"
    path.write_text(yaml.safe_dump(FLAWED))
    png = tmp_path / "flawed.png"
    assert main(["map", "check", str(path), "--png", str(png), "--json"]) == 2
    out = capsys.readouterr().out.splitlines()
    report = json.loads(out[-1])
    assert len(report["problems"]) == 5 and len(report["notes"]) == 2
    assert out[-2] == f"{path}: 5 problems, 2 notes"
    img = cv2.imread(str(png))
    # 40 px a metre: the map's 36 m (corridor ends padded by their widths) plus the margins.
    assert img.shape[1] == int((34 + 2 - (0 - 2)) * 40) + 40
    assert img[20:-30].min() < 80 and img.max() > 200  # walls and free floor both drawn
    assert main(["map", "check", "lab", "--png", str(tmp_path / "lab.png")]) == 0
    assert capsys.readouterr().out.splitlines()[-1].endswith("0 problems, 0 notes; ready to fly")
    # Bad output paths: one line, exit 2, nothing written.
    assert main(["map", "check", "lab", "--png", str(tmp_path / "lab.jpg")]) == 2
    assert main(["map", "check", "lab", "--png", str(tmp_path / "no" / "lab.png")]) == 2
    err = capsys.readouterr().err.splitlines()
    assert "give a file name ending in .png" in err[0] and "cannot write the picture" in err[1]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["flawed.png", "flawed.yaml", "lab.png"]


def test_fly_and_follow_mention_a_maps_problems_in_one_line(capsys):
    from groundstation import cli
    cli._mention_map_problems(parse_map(FLAWED), "flawed.yaml")
    out = capsys.readouterr().out
    assert out.count("\n") == 1 and out.startswith("note: flawed.yaml has 5 problems (first: ")
    assert out.rstrip().endswith("`groundstation map check flawed.yaml` lists them")
    cli._mention_map_problems(load_map("lab"), "lab")
    assert capsys.readouterr().out == ""
