"""HomeSpec -> mujoco.MjSpec -> MjModel.

Floor tiles per room, walls (door openings cut, lintels above doors), furniture as simple composite
shapes inside each receptacle's box with a well-defined top surface (tables are a top on legs, so
one can see under them), dynamic objects as mocap bodies so that they can be teleported.
Names: `rec/<index>_<Class>`, `obj/<Class>`, `wall/<k>`, `floor/<room>`. Lights cast no shadows.
"""

from __future__ import annotations

import math

import sim  # noqa: F401  (MUJOCO_GL before mujoco)
from sim.homespec import HomeSpec, Receptacle

import mujoco
import numpy as np

PARKED_Z = -5.0  # mocap objects wait below the floor until teleported
# The ground plane's rendering grid (m; MuJoCo's third plane size). Each grid cell is drawn, and at
# 0.1 m the ~27 m plane was 60 % of a head-camera frame on llvmpipe; at 1 m segmentation is the same
# pixel for pixel and RGB differs only in the ground's shading (benchmarks/render_cost.py).
GROUND_GRID_M = 1.0

ROOM_COLOURS = {
    "Kitchen": (0.86, 0.80, 0.66),
    "LivingRoom": (0.78, 0.72, 0.62),
    "Bedroom": (0.70, 0.74, 0.80),
    "Bathroom": (0.80, 0.86, 0.86),
}
RECEPTACLE_COLOURS = {
    "CounterTop": (0.55, 0.55, 0.58),
    "Plate": (0.95, 0.95, 0.92),
    "Pot": (0.35, 0.35, 0.38),
    "ShelvingUnit": (0.55, 0.40, 0.25),
    "Chair": (0.50, 0.33, 0.20),
    "DiningTable": (0.60, 0.42, 0.26),
    "Dresser": (0.45, 0.30, 0.20),
    "ArmChair": (0.35, 0.45, 0.60),
    "Bed": (0.85, 0.85, 0.92),
    "Sink": (0.90, 0.92, 0.95),
    "Sofa": (0.30, 0.40, 0.55),
    "TVStand": (0.25, 0.25, 0.28),
    "GarbageCan": (0.30, 0.50, 0.30),
    "SideTable": (0.62, 0.47, 0.30),
    "Desk": (0.52, 0.40, 0.28),
    "CoffeeTable": (0.58, 0.44, 0.30),
    "Box": (0.75, 0.60, 0.40),
}
ROUND_OBJECTS = ("Apple", "Egg", "Potato", "Tomato", "BasketBall", "Lettuce")
UPRIGHT_OBJECTS = (
    "Bottle",
    "WineBottle",
    "SoapBottle",
    "SprayBottle",
    "Candle",
    "Vase",
    "SaltShaker",
    "PaperTowelRoll",
    "ToiletPaper",
    "Kettle",
    "BaseballBat",
)


def _rgba(rgb, alpha: float = 1.0):
    return [*rgb, alpha]


def _box(body, name: str, lo, hi, rgba, collide: bool = True):
    """A box geom between local corners lo and hi."""
    lo, hi = np.asarray(lo, float), np.asarray(hi, float)
    geom = body.add_geom(name=name, type=mujoco.mjtGeom.mjGEOM_BOX, size=(hi - lo) / 2, pos=(lo + hi) / 2, rgba=rgba)
    if not collide:
        geom.contype, geom.conaffinity = 0, 0
    return geom


def _local_size(rec: Receptacle) -> tuple[float, float, float]:
    """(width, depth, height) in the piece's own frame (front towards +y)."""
    sx, sy, sz = rec.box[3:]
    return (sx, sy, sz) if rec.facing in (90, 270) else (sy, sx, sz)


def _furniture_geoms(body, rec: Receptacle, room_type: str) -> None:
    """Composite shape of a receptacle in its local frame: x in [-w/2, w/2], y in [-d/2, d/2] (front +y)."""
    w, d, h = _local_size(rec)
    x, y = w / 2, d / 2
    z_top = rec.surface[4] - rec.box[2] + h / 2  # surface height above the piece's bottom
    c = _rgba(RECEPTACLE_COLOURS[rec.cls])
    n = f"rec/{rec.index}_{rec.cls}"
    leg = 0.05
    if rec.cls in ("DiningTable", "Desk", "CoffeeTable", "SideTable"):
        _box(body, f"{n}/top", (-x, -y, h - 0.04), (x, y, h), c)
        for k, (sx, sy) in enumerate(((-1, -1), (-1, 1), (1, -1), (1, 1))):
            px, py = sx * (x - 0.03 - leg / 2), sy * (y - 0.03 - leg / 2)
            _box(body, f"{n}/leg{k}", (px - leg / 2, py - leg / 2, 0), (px + leg / 2, py + leg / 2, h - 0.04), c)
    elif rec.cls == "Chair":
        _box(body, f"{n}/seat", (-x, -y, z_top - 0.04), (x, y, z_top), c)
        _box(body, f"{n}/back", (-x, -y, z_top), (x, -y + 0.05, h), c)
        for k, (sx, sy) in enumerate(((-1, -1), (-1, 1), (1, -1), (1, 1))):
            px, py = sx * (x - leg / 2), sy * (y - leg / 2)
            _box(body, f"{n}/leg{k}", (px - leg / 2, py - leg / 2, 0), (px + leg / 2, py + leg / 2, z_top - 0.04), c)
    elif rec.cls in ("ArmChair", "Sofa"):
        arm, back = (0.15, 0.22) if rec.cls == "ArmChair" else (0.18, 0.25)
        _box(body, f"{n}/base", (-x, -y, 0), (x, y, z_top), c)
        _box(body, f"{n}/back", (-x, -y, z_top), (x, -y + back, h), c)
        _box(body, f"{n}/arm0", (-x, -y + back, z_top), (-x + arm, y, z_top + 0.2), c)
        _box(body, f"{n}/arm1", (x - arm, -y + back, z_top), (x, y, z_top + 0.2), c)
    elif rec.cls == "Bed":
        _box(body, f"{n}/frame", (-x, -y, 0), (x, y, z_top - 0.2), _rgba((0.45, 0.32, 0.22)))
        _box(body, f"{n}/mattress", (-x + 0.02, -y + 0.08, z_top - 0.2), (x - 0.02, y - 0.02, z_top), c)
        _box(body, f"{n}/headboard", (-x, -y, z_top - 0.2), (x, -y + 0.08, h), _rgba((0.45, 0.32, 0.22)))
    elif rec.cls == "ShelvingUnit":
        from sim.furniture import shelf_heights

        _box(body, f"{n}/side0", (-x, -y, 0), (-x + 0.03, y, h), c)
        _box(body, f"{n}/side1", (x - 0.03, -y, 0), (x, y, h), c)
        _box(body, f"{n}/backpanel", (-x + 0.03, -y, 0), (x - 0.03, -y + 0.02, h), c)
        for k, z in enumerate([0.1] + shelf_heights(h)):
            _box(body, f"{n}/shelf{k}", (-x + 0.03, -y + 0.02, z - 0.02), (x - 0.03, y, z), c)
    elif rec.cls == "Sink":
        if room_type == "Bathroom":
            _box(body, f"{n}/pedestal", (-0.1, -y + 0.05, 0), (0.1, -y + 0.25, z_top - 0.02), c)
        else:
            _box(body, f"{n}/cabinet", (-x, -y, 0), (x, y, z_top - 0.02), _rgba(RECEPTACLE_COLOURS["CounterTop"]))
        _basin(body, n, x, y, z_top, h, c)
    elif rec.cls in ("Pot", "Box"):
        _basin(body, n, x, y, z_top, h, c, wall=0.015)
    else:  # solid pieces: CounterTop, Dresser, TVStand, GarbageCan, Plate
        _box(body, f"{n}/body", (-x, -y, 0), (x, y, h), c)


def _basin(body, n: str, x: float, y: float, z_floor: float, h: float, c, wall: float = 0.04) -> None:
    """A floor at z_floor and four rim walls up to h: sinks, pots and boxes."""
    _box(body, f"{n}/floor", (-x, -y, max(0.0, z_floor - 0.02)), (x, y, z_floor), c)
    _box(body, f"{n}/rim0", (-x, -y, z_floor), (x, -y + wall, h), c)
    _box(body, f"{n}/rim1", (-x, y - wall, z_floor), (x, y, h), c)
    _box(body, f"{n}/rim2", (-x, -y + wall, z_floor), (-x + wall, y - wall, h), c)
    _box(body, f"{n}/rim3", (x - wall, -y + wall, z_floor), (x, y - wall, h), c)


def object_geom_type(cls: str):
    if cls in ROUND_OBJECTS:
        return mujoco.mjtGeom.mjGEOM_ELLIPSOID
    if cls in UPRIGHT_OBJECTS:
        return mujoco.mjtGeom.mjGEOM_CYLINDER
    return mujoco.mjtGeom.mjGEOM_BOX


def _object_colour(index: int):
    hue = (index * 0.618034) % 1.0
    import colorsys

    return _rgba(colorsys.hsv_to_rgb(hue, 0.85, 0.95))


def home_spec(home: HomeSpec, object_boxes: np.ndarray | None = None) -> mujoco.MjSpec:
    """The MjSpec of a home; dynamic objects sit at `object_boxes` [N_obj, 6] or are parked below the floor."""
    spec = mujoco.MjSpec()
    spec.modelname = f"home_{home.seed}"
    spec.option.timestep = 0.005  # divides the 0.2 s control tick
    spec.option.integrator = mujoco.mjtIntegrator.mjINT_IMPLICITFAST  # the robot's stiff lateral grip needs it
    spec.visual.global_.offwidth = 1600
    spec.visual.global_.offheight = 1600
    spec.visual.headlight.ambient = [0.35, 0.35, 0.35]
    spec.visual.headlight.diffuse = [0.25, 0.25, 0.25]
    spec.visual.headlight.specular = [0.0, 0.0, 0.0]
    spec.visual.quality.shadowsize = 0
    world = spec.worldbody
    xs = [v for room in home.rooms for r in room.rects for v in (r[0], r[2])]
    ys = [v for room in home.rooms for r in room.rects for v in (r[1], r[3])]
    cx, cy = (min(xs) + max(xs)) / 2, (min(ys) + max(ys)) / 2
    extent = max(max(xs) - min(xs), max(ys) - min(ys))
    world.add_light(
        name="sun",
        pos=[cx, cy, home.ceiling_height + extent],
        dir=[0.2, 0.1, -1],
        type=mujoco.mjtLightType.mjLIGHT_DIRECTIONAL,
        castshadow=False,
        diffuse=[0.4, 0.4, 0.4],
        specular=[0.05, 0.05, 0.05],
    )
    world.add_geom(
        name="ground",
        type=mujoco.mjtGeom.mjGEOM_PLANE,
        size=[extent + 5, extent + 5, GROUND_GRID_M],
        pos=[cx, cy, -0.002],
        rgba=[0.35, 0.38, 0.35, 1],
    )
    floors = world.add_body(name="floors")
    for room in home.rooms:
        for k, (x0, y0, x1, y1) in enumerate(room.rects):
            _box(
                floors,
                f"floor/{room.index}_{room.type}/{k}",
                (x0, y0, -0.01),
                (x1, y1, 0.0),
                _rgba(ROOM_COLOURS[room.type]),
            )
    walls = world.add_body(name="walls")
    from sim.raster import wall_rect

    for k, wall in enumerate(home.walls):
        x0, y0, x1, y1 = wall_rect(wall)
        _box(walls, f"wall/{k}", (x0, y0, wall.bottom), (x1, y1, wall.bottom + wall.height), [0.93, 0.92, 0.88, 1])
    for rec in home.receptacles:
        cx, cy, cz, _, _, sz = rec.box
        yaw = math.radians(rec.facing - 90)
        body = world.add_body(
            name=f"rec/{rec.index}_{rec.cls}",
            pos=[cx, cy, cz - sz / 2],
            quat=[math.cos(yaw / 2), 0, 0, math.sin(yaw / 2)],
        )
        _furniture_geoms(body, rec, home.rooms[rec.room].type)
    for k, obj in enumerate(home.objects):
        if object_boxes is None:
            pos = [0.0, 0.0, PARKED_Z - k]
        else:
            pos = list(object_boxes[k][:3])
        body = world.add_body(name=f"obj/{obj.cls}", pos=pos, mocap=True)
        sx, sy, sz = obj.size
        geom = body.add_geom(name=f"obj/{obj.cls}", type=object_geom_type(obj.cls), rgba=_object_colour(k))
        if geom.type == mujoco.mjtGeom.mjGEOM_CYLINDER:
            geom.size = [min(sx, sy) / 2, sz / 2, 0]
        else:
            geom.size = [sx / 2, sy / 2, sz / 2]
        geom.contype, geom.conaffinity = 0, 0  # teleported, not pushed around
    return spec


def compile_home(home: HomeSpec, object_boxes: np.ndarray | None = None) -> mujoco.MjModel:
    return home_spec(home, object_boxes).compile()
