"""Random machined-part families for held-out reverse-engineering benchmarks (not templates: no ``cad.template``).

Each family is a function ``(rng) -> (build123d Solid, params dict)`` drawing its dimensions from ``rng``
(millimetres, Z-up). The families are the ones the primitive fitting was *not* developed on: pipe elbows
(tori between cylinders, flanges), countersunk plates (cone seats), blocks with every edge filleted or
chamfered, slotted plates, plates with bosses, revolved profiles (lines and arcs: cylinders, cones,
planes, tori), thin-walled cups and blocks with patterns of small holes. ``generate_parts(seed, n)``
builds ``n`` parts cycling through the families, each from its own ``np.random.default_rng([seed, i])``
stream, so part i does not depend on how many parts are built.
"""

from __future__ import annotations

import build123d as bd
import numpy as np

from splatbridge import NodeError

_MIN = (bd.Align.CENTER, bd.Align.CENTER, bd.Align.MIN)


def _one_solid(shape, name: str) -> bd.Solid:
    solids = shape.solids()
    if len(solids) != 1 or not solids[0].is_valid or solids[0].volume <= 0:
        raise NodeError(f"part family '{name}': modelling produced {len(solids)} solid(s), expected one valid solid")
    return solids[0]


def elbow(rng: np.random.Generator):
    """Pipe elbow: a torus segment (bend) between two straight pipes, a flange on each end; hollow."""
    r = float(rng.uniform(6, 14))  # pipe outer radius
    R = float(rng.uniform(2.0, 3.5)) * r  # bend radius
    bend = float(rng.choice([60.0, 90.0, 120.0]))
    L1, L2 = float(rng.uniform(1.0, 3.0)) * r, float(rng.uniform(1.0, 3.0)) * r
    wall = float(rng.uniform(0.15, 0.3)) * r
    fr, ft = float(rng.uniform(1.5, 2.0)) * r, float(rng.uniform(0.25, 0.5)) * r

    def body(rad, extra):
        tor = bd.Torus(R, rad, major_angle=bend)
        # straight pipe 1 along -Y at the torus start (angle 0: point (R, 0, 0), tangent +Y)
        p1 = bd.Pos(R, 0, 0) * bd.Rot(90, 0, 0) * bd.Cylinder(rad, L1 + extra, align=_MIN)
        a = np.deg2rad(bend)
        end = (R * np.cos(a), R * np.sin(a), 0.0)
        tangent_deg = bend + 90.0  # direction of travel at the end, in the XY plane
        p2 = bd.Pos(*end) * bd.Rot(0, 0, tangent_deg - 90) * bd.Rot(-90, 0, 0) * bd.Cylinder(rad, L2 + extra, align=_MIN)
        return tor + p1 + p2, end, tangent_deg

    outer, end, tdeg = body(r, 0.0)
    f1 = bd.Pos(R, -L1, 0) * bd.Rot(-90, 0, 0) * bd.Cylinder(fr, ft, align=_MIN)
    a = np.deg2rad(tdeg)
    e2 = np.array(end) + L2 * np.array([np.cos(a), np.sin(a), 0.0])
    f2 = bd.Pos(*e2) * bd.Rot(0, 0, tdeg - 90) * bd.Rot(90, 0, 0) * bd.Cylinder(fr, ft, align=_MIN)
    inner, _, _ = body(r - wall, ft + 1.0)
    inner = inner + bd.Pos(R, -L1 - ft - 0.5, 0) * bd.Rot(-90, 0, 0) * bd.Cylinder(r - wall, ft + 1.0, align=_MIN)
    inner = inner + bd.Pos(*(e2 + 0.0)) * bd.Rot(0, 0, tdeg - 90) * bd.Rot(-90, 0, 0) * bd.Cylinder(r - wall, ft + 1.0, align=_MIN)
    solid = outer + f1 + f2 - inner
    return _one_solid(solid, "elbow"), {"r": r, "R": R, "bend_deg": bend, "wall": wall}


def countersunk_plate(rng: np.random.Generator):
    """Plate with a grid of countersunk through holes (cone seats) and one counterbore."""
    L, W, T = float(rng.uniform(60, 140)), float(rng.uniform(40, 90)), float(rng.uniform(8, 16))
    nx, ny = int(rng.integers(2, 4)), int(rng.integers(1, 3))
    d = float(rng.uniform(4, 7))
    cs_d = d * float(rng.uniform(1.8, 2.2))
    angle = float(rng.choice([82.0, 90.0, 100.0]))
    with bd.BuildPart() as bp:
        bd.Box(L, W, T)
        top = bp.faces().sort_by(bd.Axis.Z)[-1]
        with bd.Locations(top):
            with bd.GridLocations(L / (nx + 1), W / (ny + 1), nx, ny):
                bd.CounterSinkHole(radius=d / 2, counter_sink_radius=cs_d / 2, counter_sink_angle=angle)
    return _one_solid(bp.part, "countersunk_plate"), {"L": L, "W": W, "T": T, "holes": nx * ny, "d": d, "angle": angle}


def filleted_block(rng: np.random.Generator):
    """Block with every edge filleted (cylinders along the edges, spheres at the corners) or chamfered."""
    L, W, H = float(rng.uniform(30, 90)), float(rng.uniform(25, 70)), float(rng.uniform(15, 40))
    kind = "fillet" if rng.random() < 0.6 else "chamfer"
    rad = float(rng.uniform(0.08, 0.2)) * min(L, W, H)
    box = bd.Box(L, W, H)
    hole = float(rng.uniform(0.15, 0.3)) * min(L, W)
    box = box - bd.Cylinder(hole / 2, H)
    outer_edges = [e for e in box.edges() if not (e.geom_type == bd.GeomType.CIRCLE)]
    box = box.fillet(rad, outer_edges) if kind == "fillet" else box.chamfer(rad, None, outer_edges)
    return _one_solid(box, "filleted_block"), {"L": L, "W": W, "H": H, "edge": kind, "size": rad, "hole": hole}


def slotted_plate(rng: np.random.Generator):
    """Plate with through slots (two planes + two half cylinders each) and a blind pocket slot."""
    L, W, T = float(rng.uniform(80, 160)), float(rng.uniform(40, 80)), float(rng.uniform(6, 14))
    n = int(rng.integers(2, 4))
    sw = float(rng.uniform(6, 12))
    sl = float(rng.uniform(2.5, 4.0)) * sw
    with bd.BuildPart() as bp:
        bd.Box(L, W, T)
        with bd.BuildSketch(bp.faces().sort_by(bd.Axis.Z)[-1]):
            with bd.GridLocations(L / (n + 1), 0, n, 1):
                bd.SlotOverall(sl, sw, rotation=90)
        bd.extrude(amount=-T, mode=bd.Mode.SUBTRACT)
        with bd.BuildSketch(bp.faces().sort_by(bd.Axis.Z)[-1]):
            with bd.Locations((0, W / 2 - sw, 0)):
                bd.SlotOverall(L * 0.6, sw * 0.8)
        bd.extrude(amount=-T / 2, mode=bd.Mode.SUBTRACT)
    return _one_solid(bp.part, "slotted_plate"), {"L": L, "W": W, "T": T, "slots": n, "slot_w": sw}


def bossed_plate(rng: np.random.Generator):
    """Plate with cylindrical bosses, each with a blind hole and a chamfered top edge."""
    L, W, T = float(rng.uniform(60, 140)), float(rng.uniform(50, 100)), float(rng.uniform(6, 12))
    n = int(rng.integers(2, 5))
    br = float(rng.uniform(5, 10))
    bh = float(rng.uniform(8, 20))
    hr = br * float(rng.uniform(0.35, 0.6))
    part = bd.Box(L, W, T, align=_MIN)
    xs = np.linspace(-L / 2 + 1.8 * br, L / 2 - 1.8 * br, n)
    for i, x in enumerate(xs):
        y = (W / 4) * (1 if i % 2 else -1)
        boss = bd.Pos(float(x), float(y), T) * bd.Cylinder(br, bh, align=_MIN)
        boss = boss.chamfer(min(1.5, 0.2 * br), None, boss.edges().sort_by(bd.Axis.Z)[-1:])
        part = part + boss - bd.Pos(float(x), float(y), T + bh * 0.3) * bd.Cylinder(hr, bh, align=_MIN)
    return _one_solid(part, "bossed_plate"), {"L": L, "W": W, "T": T, "bosses": n, "boss_r": br}


def revolved_profile(rng: np.random.Generator):
    """Turned part: a profile of lines and one concave arc revolved about Z (cylinders, cones, planes, torus)."""
    r0 = float(rng.uniform(10, 25))
    h = [float(rng.uniform(8, 25)) for _ in range(4)]
    r1 = r0 * float(rng.uniform(0.55, 0.8))
    r2 = r1 * float(rng.uniform(1.2, 1.6))
    groove = float(rng.uniform(0.25, 0.45)) * min(h[2], r2 - 2)
    z = np.cumsum([0] + h)
    # profile in the XZ plane: (radius, z)
    with bd.BuildPart() as bp:
        with bd.BuildSketch(bd.Plane.XZ):
            with bd.BuildLine():
                pts = [(0, z[0]), (r0, z[0]), (r0, z[1]), (r1, z[1] + 0.5 * h[1]), (r1, z[2]), (r2, z[2])]
                bd.Polyline(*pts)
                gm = z[2] + h[2] / 2
                bd.Line((r2, z[2]), (r2, gm - groove))
                bd.ThreePointArc((r2, gm - groove), (r2 - groove, gm), (r2, gm + groove))
                bd.Line((r2, gm + groove), (r2, z[3]))
                bd.Polyline((r2, z[3]), (r1 * 0.7, z[4]), (0, z[4]), (0, z[0]))
            bd.make_face()
        bd.revolve(axis=bd.Axis.Z)
    return _one_solid(bp.part, "revolved_profile"), {"r0": r0, "r1": r1, "r2": r2, "groove": groove, "h": h}


def thin_cup(rng: np.random.Generator):
    """Thin-walled cup or box: a cylinder or rounded box shelled from the top, wall 1-3 mm."""
    wall = float(rng.uniform(1.0, 3.0))
    if rng.random() < 0.5:
        r, h = float(rng.uniform(15, 40)), float(rng.uniform(20, 60))
        body = bd.Cylinder(r, h, align=_MIN)
        dims = {"shape": "cylinder", "r": r, "h": h}
    else:
        L, W, h = float(rng.uniform(30, 80)), float(rng.uniform(25, 60)), float(rng.uniform(15, 40))
        body = bd.Box(L, W, h, align=_MIN)
        body = body.fillet(float(rng.uniform(3, 8)), body.edges().filter_by(bd.Axis.Z))
        dims = {"shape": "box", "L": L, "W": W, "h": h}
    top = body.faces().sort_by(bd.Axis.Z)[-1]
    cup = bd.offset(body, amount=-wall, openings=[top])
    return _one_solid(cup, "thin_cup"), {**dims, "wall": wall}


def hole_pattern_block(rng: np.random.Generator):
    """200 mm-class block with a pattern of small holes (a few mm) on its top and one side."""
    L, W, H = float(rng.uniform(150, 220)), float(rng.uniform(80, 140)), float(rng.uniform(25, 50))
    d = float(rng.uniform(3, 6))
    depth = float(rng.uniform(8, 15))
    nx, ny = int(rng.integers(4, 7)), int(rng.integers(2, 4))
    with bd.BuildPart() as bp:
        bd.Box(L, W, H)
        with bd.Locations(bp.faces().sort_by(bd.Axis.Z)[-1]):
            with bd.GridLocations(L / (nx + 1), W / (ny + 1), nx, ny):
                bd.Hole(d / 2, depth)
        with bd.Locations(bp.faces().sort_by(bd.Axis.X)[-1]):
            with bd.GridLocations(W / 4, H / 3, 3, 2):
                bd.Hole(d / 2 * 1.2, depth)
    return _one_solid(bp.part, "hole_pattern_block"), {"L": L, "W": W, "H": H, "d": d, "holes": nx * ny + 6}


FAMILIES = {
    "elbow": elbow,
    "countersunk_plate": countersunk_plate,
    "filleted_block": filleted_block,
    "slotted_plate": slotted_plate,
    "bossed_plate": bossed_plate,
    "revolved_profile": revolved_profile,
    "thin_cup": thin_cup,
    "hole_pattern_block": hole_pattern_block,
}


def generate_part(seed: int, i: int):
    """Part i of the set drawn from ``seed``: (name, Solid, params). Family = i mod len(FAMILIES)."""
    fam = list(FAMILIES)[i % len(FAMILIES)]
    rng = np.random.default_rng([seed, i])
    for attempt in range(5):  # a draw that does not model (fillet too large, ...) is redrawn from the same stream
        try:
            solid, params = FAMILIES[fam](rng)
            return f"{fam}_{i:02d}", solid, params
        except Exception:  # noqa: BLE001  (OCC raises assorted errors on impossible geometry)
            if attempt == 4:
                raise
    raise AssertionError("unreachable")


def generate_parts(seed: int, n: int):
    """[(name, Solid, params)] for parts 0..n-1 of the set drawn from ``seed``."""
    return [generate_part(seed, i) for i in range(n)]
