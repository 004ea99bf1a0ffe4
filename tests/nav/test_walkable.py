import numpy as np
import pytest

from navol.errors import ConfigError, SceneError
from navol.nav.walkable import WalkableMap, WalkableMapConfig
from navol.scenes import Level, MeshBuilder
from tests.conftest import BOX, FLOOR, WALL, make_room
from tests.nav.conftest import table_room


def test_grid_convention_and_transforms(room):
    m = WalkableMap.build(room, 0, 0.2, 1.0)
    r = m.resolution
    assert r == 0.05 and m.origin.shape == (2,) and m.origin.dtype == np.float64
    # cell (i, j) centre at origin + (j, i) * res
    i, j = 30, 41
    xy = m.grid_to_world(np.array([j, i]))
    np.testing.assert_allclose(xy, m.origin + np.array([j * r, i * r]))
    np.testing.assert_allclose(m.world_to_grid(xy), [j, i])
    ci, cj, inside = m.cell_of(xy + 0.01)
    assert (ci, cj, inside) == (i, j, True)
    assert m.walkable.dtype == bool and m.free.dtype == bool
    assert m.clearance.dtype == np.float32 and m.islands.dtype == np.int32
    assert m.floor_height.dtype == np.float32 and abs(m.floor_z) < 1e-9


def test_room_free_space_and_clearance(room):
    m = WalkableMap.build(room, 0, 0.2, 1.0)
    # inner walls at 0.1 m: a point 0.5 m from the wall face has ~0.5 m clearance
    c = m.clearance_at(np.array([[0.6, 3.0], [3.0, 3.0], [0.25, 3.0]]))
    assert abs(c[0] - 0.5) < 0.04 and abs(c[1] - 2.9) < 0.04 and c[2] < 0.2
    assert m.is_free(np.array([[3.0, 3.0], [0.25, 3.0], [-1.0, 3.0]])).tolist() == [True, False, False]
    assert m.num_islands == 1
    # free area ~ (5.8 - 0.4)^2
    assert abs(m.free_area() - 5.4 ** 2) < 0.6
    assert (m.islands[~m.free] == -1).all() and (m.islands[m.free] == 0).all()


def test_box_obstacle_blocks_and_closed_solid_interior_is_not_floor():
    s = make_room(boxes=[((2, 2, 0), (3, 3, 0.5))])
    m = WalkableMap.build(s, 0, 0.05, 0.3)  # shorter than the box: its interior must still block
    assert not m.walkable[m.cell_of(np.array([2.5, 2.5]))[:2]]
    assert m.is_free(np.array([[2.5, 1.85]]))[0]


def test_table_is_obstacle_for_tall_agent_and_passable_for_short():
    tall = WalkableMap.build(table_room(), 0, 0.15, 1.0)
    short = tall.with_agent(0.15, 0.5)
    centre = np.array([[2.5, 2.5]])
    assert not tall.is_free(centre)[0]
    assert short.is_free(centre)[0]
    assert abs(tall.overhead[tall.cell_of(centre[0])[:2]] - 0.70) < 1e-3
    # a leg still blocks the short agent
    assert not short.is_free(np.array([[1.55, 1.55]]))[0]
    # cache per height bin: same arrays reused
    assert tall.with_agent(0.3, 0.5).walkable is short.walkable


def test_open_mesh_single_quad_floor():
    b = MeshBuilder()
    v = np.array([[0, 0, 0], [3, 0, 0], [3, 3, 0], [0, 3, 0]], float)
    b.add_mesh(v, np.array([[0, 1, 2], [0, 2, 3]]), FLOOR)
    s = b.build([Level("0", 0.0, -0.1, 2.0, (0, 0, 3, 3))])
    m = WalkableMap.build(s, 0, 0.2, 1.0)
    assert m.is_free(np.array([[1.5, 1.5]]))[0]
    assert np.isinf(m.overhead[m.cell_of(np.array([1.5, 1.5]))[:2]])
    assert not m.is_free(np.array([[0.1, 1.5]]))[0]  # within radius of the floor's edge


def test_other_levels_are_never_hit():
    b = MeshBuilder()
    b.add_box((0, 0, -0.05), (4, 4, 0), FLOOR, level=0)
    b.add_box((1, 1, 0), (2, 2, 1.0), BOX, level=0)  # obstacle only on level 0
    b.add_box((0, 0, 1.45), (4, 4, 1.5), FLOOR, level=1)  # level 1's floor slab right above level 0
    b.add_box((2.5, 2.5, 1.5), (3.5, 3.5, 2.5), BOX, level=1)
    levels = [Level("ground", 0.0, -0.05, 1.4, (0, 0, 4, 4)), Level("first", 1.5, 1.45, 3.0, (0, 0, 4, 4))]
    s = b.build(levels)
    m0 = WalkableMap.build(s, "ground", 0.1, 1.0)
    m1 = WalkableMap.build(s, 1, 0.1, 1.0)
    assert abs(m1.floor_z - 1.5) < 1e-9
    p = np.array([[1.5, 1.5], [3.0, 3.0]])
    assert m0.is_free(p).tolist() == [False, True]
    assert m1.is_free(p).tolist() == [True, False]
    assert np.nanmax(m1.floor_height) <= 1.5 + 1e-5


def test_ledge_and_slope_limits():
    b = MeshBuilder()
    b.add_box((0, 0, -0.05), (6, 3, 0), FLOOR)
    b.add_box((3, 0, 0), (6, 3, 0.25), FLOOR)  # a 0.25 m platform: a step too high
    s = b.build([Level("0", 0.0, -0.05, 2.0, (0, 0, 6, 3))])
    m = WalkableMap.build(s, 0, 0.05, 1.0, WalkableMapConfig(max_step_height=0.1))
    assert m.num_islands == 2
    m2 = WalkableMap.build(s, 0, 0.05, 1.0, WalkableMapConfig(max_step_height=0.3))
    assert m2.num_islands == 1


def test_steep_ramp_is_not_floor_and_no_floor_raises():
    # a 45 degree ramp: not walkable at max slope 30 (nothing else in the level), walkable at 50
    b = MeshBuilder()
    v = np.array([[0, 0, 0], [2, 0, 2], [2, 2, 2], [0, 2, 0]], float)
    b.add_mesh(v, np.array([[0, 1, 2], [0, 2, 3]]), FLOOR)
    s = b.build([Level("0", 0.0, -0.1, 3.0, (0, 0, 2, 2))])
    with pytest.raises(SceneError, match="no walkable floor"):
        WalkableMap.build(s, 0, 0.0, 1.0, WalkableMapConfig(max_floor_rise=5.0))
    assert WalkableMap.build(s, 0, 0.0, 1.0, WalkableMapConfig(max_floor_rise=5.0, max_slope_deg=50)).walkable.any()


def test_config_validation_names_field():
    with pytest.raises(ConfigError, match="WalkableMapConfig.resolution"):
        WalkableMapConfig(resolution=0.0)


# ----------------------------------------------------------------- ceilings (issue 23)
CEILING = FLOOR.__class__("ceiling", kind="ceiling")


def _ceiling_room(kind: str):
    """A 6 x 6 m room (walls 2.8 m) under a ceiling: a slab, a one-sided plane facing down or
    (wrong winding) up, or ten stacked one-sided plates (ceiling, ducts, roof)."""
    room = make_room(size=6.0, wall_h=2.8)
    b = MeshBuilder()
    b.add_mesh(room.vertices, room.faces, WALL)
    if kind == "slab":
        b.add_box((0, 0, 2.8), (6, 6, 3.0), WALL)
    else:
        quad = np.array([[0, 1, 2], [0, 2, 3]])
        for z in ([2.8] if kind != "plates" else np.linspace(2.8, 4.0, 10)):
            v = np.array([[0, 0, z], [6, 0, z], [6, 6, z], [0, 6, z]], float)
            b.add_mesh(v, quad if kind == "up" else quad[:, ::-1], CEILING)
    top = 4.0 if kind == "plates" else 3.0
    return b.build([Level("0", 0.0, -0.05, top, (0.0, 0.0, 6.0, 6.0))])


@pytest.mark.parametrize("kind", ["slab", "down", "up", "plates"])
def test_the_floor_under_a_ceiling_is_walkable(kind):
    open_room = WalkableMap.build(make_room(size=6.0, wall_h=2.8), 0, 0.2, 1.0)
    m = WalkableMap.build(_ceiling_room(kind), 0, 0.2, 1.0)
    assert m.free_area() == pytest.approx(open_room.free_area(), rel=0.005) and m.num_islands == 1
    i, j, _ = m.cell_of(np.array([3.0, 3.0]))
    assert m.overhead[i, j] == pytest.approx(2.8, abs=0.01)
    assert not WalkableMap.build(_ceiling_room(kind), 0, 0.2, 2.9).free.any()  # taller than the room


def test_open_bottom_walls_still_block():
    # walls as boxes without a bottom face: the floor under them is inside a solid (horizontal rays
    # from there meet the walls' faces from behind), unlike the room under a one-sided ceiling
    b = MeshBuilder()
    b.add_box((0, 0, -0.05), (6, 6, 0), FLOOR)
    for lo, hi in (((0, 0, 0), (6, 0.2, 2.5)), ((0, 5.8, 0), (6, 6, 2.5)), ((0, 0, 0), (0.2, 6, 2.5)),
                   ((5.8, 0, 0), (6, 6, 2.5)), ((2.9, 0, 0), (3.1, 6, 2.5))):
        s = MeshBuilder()
        s.add_box(lo, hi, WALL)
        box = s.build()
        keep = box.face_normals()[:, 2] > -0.5  # drop the bottom
        b.add_mesh(box.vertices, box.faces[keep], WALL)
    scene = b.build([Level("0", 0.0, -0.05, 2.5, (0.0, 0.0, 6.0, 6.0))])
    m = WalkableMap.build(scene, 0, 0.2, 1.0)
    assert m.num_islands == 2  # the middle wall splits the room
    assert not m.walkable[m.cell_of(np.array([3.0, 3.0]))[:2]]


def _panel_room(z0: float):
    """A 6 x 4 m floor split at x = 3 by a one-sided vertical panel from z0 to 2.5 m (a scanned wall)."""
    b = MeshBuilder()
    b.add_box((0, 0, -0.05), (6, 4, 0), FLOOR)
    v = np.array([[3, 0, z0], [3, 4, z0], [3, 4, 2.5], [3, 0, 2.5]], float)
    b.add_mesh(v, np.array([[0, 1, 2], [0, 2, 3]]), WALL)
    return b.build([Level("0", 0.0, -0.05, 2.5, (0.0, 0.0, 6.0, 4.0))])


def test_a_thin_wall_without_a_top_splits_the_floor():
    m = WalkableMap.build(_panel_room(0.0), 0, 0.2, 1.0)
    assert m.num_islands == 2
    assert WalkableMap.build(_panel_room(0.0), 0, 0.2, 1.0, WalkableMapConfig(thin_walls=False)).num_islands == 1
    hanging = WalkableMap.build(_panel_room(1.5), 0, 0.2, 1.0)  # a panel from 1.5 m: a 1 m robot passes under
    assert hanging.num_islands == 1 and hanging.with_agent(0.2, 1.7).num_islands == 2
    i, j, _ = hanging.cell_of(np.array([3.0, 2.0]))
    assert 1.4 <= hanging.overhead[i, j] <= 1.6


def test_thin_walls_leave_closed_solids_alone():
    room = make_room(boxes=[((2, 2, 0), (3, 3, 0.75))])
    a = WalkableMap.build(room, 0, 0.2, 1.0)
    b = WalkableMap.build(room, 0, 0.2, 1.0, WalkableMapConfig(thin_walls=False))
    assert np.array_equal(a.overhead, b.overhead) and np.array_equal(a.free, b.free)
