"""Procedural primitives made with numpy/trimesh: training objects shaped like what YCB holds (cans, boxes,
bottles, fruit, cups, bowls, a mug, tools), never YCB itself. See ``docs/objects.md``, "Primitives".

Each object ``primitives/<kind>_<NN>`` draws its sizes from its own seeded generator (seed + name), so
adding kinds or objects never changes the others. Its files are built once into
``<cache>/primitives/<key>/<kind>_<NN>/`` (``key``: hash of :data:`GENERATOR_VERSION`, seed, per_kind):

* ``visual.obj``: the true surface, watertight (cups, bowls and the mug are thick-walled shells, the mug's
  handle is welded into its wall as one manifold surface); grasp sampling and SDF labels read this;
* ``collision.obj``: convex pieces, one ``o`` group each (pybullet's URDF loader makes an OBJ with several
  groups a compound of convex hulls): one hull for convex kinds, bottom + wall wedges (+ handle segments)
  for the open kinds, body + neck for bottles, handle + head for tools;
* ``model.urdf`` (one link, meshes by relative path, inertial origin at the link origin = the centre of
  mass; pybullet computes the inertia from the collision shape) and ``meta.json`` (written last: the
  completion marker).

Every file is written to a temporary name and ``os.replace``d, and the bytes depend only on the seed, so
concurrent builders of one cache are harmless. trimesh and scipy are imported only when a file is built.
"""
from __future__ import annotations

import colorsys
import contextlib
import hashlib
import json
import os
import re
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..files import atomic_write_text
from ..paths import cache_dir as default_cache_dir
from .base import ObjectSet, ObjectSpec

GENERATOR_VERSION = 1
"""Bump when any shape changes: it is part of the cache key."""
KINDS: tuple[str, ...] = ("box", "cylinder", "sphere", "capsule", "ellipsoid", "bottle", "cup", "bowl", "mug", "tool")
"""The kinds of the ``"primitives"`` set (and so of ``"training"``): fixed, so its names and scenes never change."""
SHAPE_KINDS: tuple[str, ...] = ("box", "slab", "rounded_box", "oval_bottle", "plate", "capsule")
"""The kinds of the ``"shapes"`` set: the shapes whose YCB counterparts the benchmark drops most
(``experiments/drop_anatomy``: boxes, the potted meat can, the mustard bottle, scissors, the marker)."""
ALL_KINDS: tuple[str, ...] = KINDS + tuple(k for k in SHAPE_KINDS if k not in KINDS)
PACKED_DENSITY = (200.0, 1000.0)
"""Density range (kg/m^3, uniform per object) of the shapes kinds added for the ``"shapes"`` set: packaged
goods, as YCB's (cracker box about 175, sugar box 730, potted meat can 725, mustard bottle about 1000)."""
SHELL_KINDS = frozenset({"cup", "bowl", "mug"})
"""Kinds whose mass is shell material (``SHELL_DENSITY``); the others are solids (``SOLID_DENSITY``)."""
ROLLING_KINDS = frozenset({"sphere", "ellipsoid", "capsule", "cylinder", "bottle", "cup", "oval_bottle"})
"""Kinds that can roll: they get rolling/spinning friction (as YCB's balls and cans) so they settle."""
SOLID_DENSITY = 500.0
SHELL_DENSITY = 1000.0
MASS_RANGE = (0.03, 0.6)
LATERAL_FRICTION = 0.9
ROLLING_FRICTION = 0.001
WIDE_FRACTION = 0.15
"""Share of graspable widths drawn in 7.5-9 cm (at or past the 8 cm opening: realistic negatives)."""
SECTIONS = 32
"""Segments around the axis of every surface of revolution."""
WEDGES = 16
"""Convex wall pieces around a cup, bowl or mug (two sections each)."""


@dataclass
class Shape:
    """A generated object before it is written: true surface, convex collision pieces, material."""

    vertices: np.ndarray
    faces: np.ndarray
    pieces: list[np.ndarray]
    """Point sets whose convex hulls make the collision shape."""
    density: float
    params: dict = field(default_factory=dict)
    """The drawn sizes (metres), for meta.json."""
    opening: tuple[np.ndarray, float] | None = None
    """Open kinds: centre of the rim circle (link frame before centring) and the inner rim radius."""


# ------------------------------------------------------------------------------------------ geometry helpers


def _lathe(profile: list[tuple[float, float]], sections: int = SECTIONS):
    """Surface of revolution about z of a closed profile ``[(r, z), ...]`` that starts and ends on the axis.

    Walking the profile, the material must be on the left (r to the right, z up), which gives outward
    faces. Returns vertices, faces, ``ids[i, j]`` (vertex of profile point i at section j; one vertex for
    points on the axis) and each face's ``segment * sections + section`` key.
    """
    th = 2 * np.pi * np.arange(sections) / sections
    verts, ids = [], []
    for r, z in profile:
        if r <= 0:
            ids.append(np.full(sections, len(verts)))
            verts.append((0.0, 0.0, z))
        else:
            ids.append(np.arange(len(verts), len(verts) + sections))
            verts.extend(zip(r * np.cos(th), r * np.sin(th), np.full(sections, z)))
    ids = np.array(ids)
    faces, keys = [], []
    for i in range(len(profile) - 1):
        a, b = ids[i], ids[i + 1]
        a1, b1 = np.roll(a, -1), np.roll(b, -1)
        key = i * sections + np.arange(sections)
        for tri in (np.stack([a, b1, b], 1), np.stack([a, a1, b1], 1)):
            ok = (tri[:, 0] != tri[:, 1]) & (tri[:, 1] != tri[:, 2]) & (tri[:, 0] != tri[:, 2])
            faces.append(tri[ok])
            keys.append(key[ok])
    return np.array(verts, dtype=float), np.concatenate(faces), ids, np.concatenate(keys)


def _wedge_pieces(verts, ids, rows, wedges: int = WEDGES) -> list[np.ndarray]:
    """Point sets of ``wedges`` angular sectors of the profile rows ``rows`` (boundary sections shared)."""
    sections = ids.shape[1]
    step = sections // wedges
    out = []
    for w in range(wedges):
        cols = [(w * step + k) % sections for k in range(step + 1)]
        out.append(verts[np.unique(ids[np.ix_(rows, cols)])])
    return out


def _ring_to_rectangle(ring: np.ndarray, corners: np.ndarray) -> np.ndarray:
    """Triangles filling a centred rectangle around a regular polygon: ``ring`` has N (a multiple of 4)
    vertices counter-clockwise from angle 0, ``corners`` one per quadrant (+y+z, -y+z, -y-z, +y-z). Each ring
    edge fans to its quadrant's corner (which sees it), and the two corners beside each axis close the gap."""
    n, q = len(ring), len(ring) // 4
    tris = [(ring[k], ring[(k + 1) % n], corners[k // q]) for k in range(n)]
    tris += [(corners[j - 1], ring[j * q], corners[j]) for j in range(4)]
    return np.array(tris)


def _width(rng: np.random.Generator, lo: float = 0.02) -> float:
    """A graspable width: U(lo, 7.5 cm), or with probability WIDE_FRACTION U(7.5, 9 cm) (a likely negative)."""
    wide = rng.random() < WIDE_FRACTION
    return float(rng.uniform(0.075, 0.09) if wide else rng.uniform(lo, 0.075))


def _sphere_profile(n: int = 16) -> list[tuple[float, float]]:
    phi = np.linspace(-np.pi / 2, np.pi / 2, n + 1)
    return [(0.0 if k in (0, n) else float(np.cos(f)), float(np.sin(f))) for k, f in enumerate(phi)]


def _solid(verts, faces, density, **params) -> Shape:
    return Shape(verts, faces, [verts], density, params)


# ------------------------------------------------------------------------------------------------ the kinds


def _box(rng):
    """An upright box: one horizontal side graspable."""
    a = _width(rng, 0.025)
    b = float(rng.uniform(max(a, 0.03), 0.15))
    h = float(rng.uniform(0.03, 0.2))
    sx, sy = (a, b) if rng.random() < 0.5 else (b, a)
    v = np.array([(x, y, z) for x in (-sx / 2, sx / 2) for y in (-sy / 2, sy / 2) for z in (0.0, h)])
    f = np.array([(0, 1, 3), (0, 3, 2), (4, 6, 7), (4, 7, 5), (0, 4, 5), (0, 5, 1),
                  (2, 3, 7), (2, 7, 6), (0, 2, 6), (0, 6, 4), (1, 5, 7), (1, 7, 3)])
    return _solid(v, f, SOLID_DENSITY, size=[sx, sy, h])


def _cylinder(rng):
    """An upright cylinder (a can)."""
    d, h = _width(rng, 0.025), float(rng.uniform(0.04, 0.2))
    v, f, _, _ = _lathe([(0, 0), (d / 2, 0), (d / 2, h), (0, h)])
    return _solid(v, f, SOLID_DENSITY, diameter=d, height=h)


def _sphere(rng):
    """A ball."""
    d = _width(rng, 0.03)
    v, f, _, _ = _lathe(_sphere_profile())
    return _solid(v * d / 2, f, SOLID_DENSITY, diameter=d)


def _ellipsoid(rng):
    """A fruit-like ellipsoid, shortest axis vertical, graspable across y."""
    g = _width(rng, 0.03)
    length = float(rng.uniform(g, min(1.6 * g, 0.12)))
    height = float(rng.uniform(0.7 * g, g))
    v, f, _, _ = _lathe(_sphere_profile())
    return _solid(v * np.array([length, g, height]) / 2, f, SOLID_DENSITY, size=[length, g, height])


def _capsule(rng):
    """A capsule lying along x (a marker, roughly a banana)."""
    d = _width(rng, 0.02)
    length = float(rng.uniform(max(0.06, d + 0.02), 0.2))
    r, half = d / 2, (length - d) / 2
    prof = [(x * r, z * r + (half if z > 0 else -half)) for x, z in _sphere_profile()]
    prof = prof[:9] + [(r, half)] + prof[9:]  # the equator ring twice: the cylinder between the caps
    v, f, _, _ = _lathe(prof)
    v = v[:, [2, 1, 0]] * np.array([1.0, 1.0, -1.0])  # lying along x (a rotation about y)
    return _solid(v, f, SOLID_DENSITY, diameter=d, length=length)


def _bottle(rng):
    """A bottle: cylinder body, cone shoulder, narrower neck; two convex pieces."""
    d = _width(rng, 0.035)
    total = float(rng.uniform(0.12, 0.2))
    R = d / 2
    r = max(0.009, R * float(rng.uniform(0.3, 0.5)))
    neck, shoulder = float(rng.uniform(0.02, 0.05)), float(rng.uniform(0.015, 0.035))
    body = total - neck - shoulder
    prof = [(0, 0), (R, 0), (R, body), (r, body + shoulder), (r, total), (0, total)]
    v, f, ids, _ = _lathe(prof)
    pieces = [v[np.unique(ids[0:4])], v[np.unique(ids[3:6])]]  # body + shoulder (convex), neck
    return Shape(v, f, pieces, SOLID_DENSITY, dict(diameter=d, height=total, neck_diameter=2 * r, neck=neck))


def _cup_dims(rng, lo):
    d = _width(rng, lo)
    return d, float(rng.uniform(0.06, 0.13)), float(rng.uniform(0.003, 0.006)), float(rng.uniform(0.005, 0.01))


def _cup_profile(R, H, t, tb, wall_z=()):
    return [(0, 0), (R, 0), *[(R, z) for z in wall_z], (R, H), (R - t, H), (R - t, tb), (0, tb)]


def _cup(rng):
    """An open thick-walled cylinder: bottom + wall wedges, so the cavity is open in pybullet too."""
    d, H, t, tb = _cup_dims(rng, 0.045)
    prof = _cup_profile(d / 2, H, t, tb)
    v, f, ids, _ = _lathe(prof)
    n = len(prof)
    pieces = [v[np.unique(ids[[0, 1, n - 2, n - 1]])]] + _wedge_pieces(v, ids, [1, 2, 3, 4])
    return Shape(v, f, pieces, SHELL_DENSITY, dict(diameter=d, height=H, wall=t, bottom=tb),
                 (np.array([0, 0, H]), d / 2 - t))


def _bowl(rng):
    """An open half-ellipsoid shell on a flat foot: foot + bands x wedges of the wall."""
    R = float(rng.uniform(0.09, 0.17)) / 2
    H = float(rng.uniform(0.035, 0.075))
    t = float(rng.uniform(0.003, 0.006))
    tb = t + float(rng.uniform(0.001, 0.004))
    foot = R * float(rng.uniform(0.3, 0.45))
    phi0 = np.arcsin(foot / R)
    C = H / np.cos(phi0)  # outer half-ellipse about (0, H), semi-axes (R, C): through (foot, 0) and the rim
    phi1 = np.arccos((H - tb) / (C - t))  # inner one, semi-axes (R - t, C - t), down to the floor z = tb
    M = 8
    u = np.linspace(0, 1, M + 1)
    po, pi = phi0 + u * (np.pi / 2 - phi0), phi1 + u * (np.pi / 2 - phi1)
    outer = [(float(R * np.sin(a)), float(H - C * np.cos(a))) for a in po]
    inner = [(float((R - t) * np.sin(a)), float(H - (C - t) * np.cos(a))) for a in pi][::-1]
    outer[0], outer[-1], inner[0], inner[-1] = (foot, 0.0), (R, H), (R - t, H), (inner[-1][0], tb)
    prof = [(0, 0), *outer, *inner, (0, tb)]
    v, f, ids, _ = _lathe(prof)
    last = len(prof) - 1
    pieces = [v[np.unique(ids[[0, 1, last - 1, last]])]]
    for k in range(M // 2):  # bands of two profile segments: the inner curve stays open
        ms = [2 * k, 2 * k + 1, 2 * k + 2]
        pieces += _wedge_pieces(v, ids, [1 + m for m in ms] + [last - 1 - m for m in ms])
    return Shape(v, f, pieces, SHELL_DENSITY, dict(diameter=2 * R, height=H, wall=t, bottom=tb, foot=2 * foot),
                 (np.array([0, 0, H]), R - t))


def _mug(rng):
    """A cup with a ring handle welded into its wall (profile rows 2-3 and 4-5 are the joints)."""
    d, H, t, tb = _cup_dims(rng, 0.05)
    H = max(H, 0.07)
    R = d / 2
    w = float(rng.uniform(0.007, 0.01))  # handle thickness (radial and vertical)
    zA, zB = H * float(rng.uniform(0.2, 0.3)), H * float(rng.uniform(0.72, 0.8))
    rho, zc = (zB - zA) / 2, (zA + zB) / 2
    reach = rho * float(rng.uniform(0.6, 0.9))
    prof = _cup_profile(R, H, t, tb, (zA - w / 2, zA + w / 2, zB - w / 2, zB + w / 2))
    v, f, ids, keys = _lathe(prof)
    S = SECTIONS
    patch = {2 * S + S - 1, 2 * S, 4 * S + S - 1, 4 * S}  # the wall quads where the handle joins: two sections wide
    f = f[~np.isin(keys, list(patch))]
    # The handle: a tube along a half ellipse in the xz plane whose end loops are the patches' boundaries.
    loop = [(-1, -1), (0, -1), (1, -1), (1, 1), (0, 1), (-1, 1)]  # (section offset, side of the centreline)
    Y = R * np.sin(2 * np.pi / S)
    segs = 12
    rings = [[ids[2 if n < 0 else 3, k % S] for k, n in loop]]
    new = []
    for s in np.linspace(0, np.pi, segs + 1)[1:-1]:
        c = np.array([R + reach * np.sin(s), 0.0, zc - rho * np.cos(s)])
        tan = np.array([reach * np.cos(s), 0.0, rho * np.sin(s)])
        tan /= np.linalg.norm(tan)
        nrm = np.array([-tan[2], 0.0, tan[0]])
        rings.append([len(v) + len(new) + i for i in range(len(loop))])
        new += [c + np.array([0, k * Y, 0]) + n * w / 2 * nrm for k, n in loop]
    rings.append([ids[5 if n < 0 else 4, k % S] for k, n in loop])  # at the top the side flips (normal -z)
    v = np.vstack([v, new])
    rings = np.array(rings)
    tube = []
    for i in range(segs):
        a, b = rings[i], rings[i + 1]
        a1, b1 = np.roll(a, -1), np.roll(b, -1)
        tube += [np.stack([a, a1, b1], 1), np.stack([a, b1, b], 1)]
    f = np.vstack([f, *tube])
    n = len(prof)
    pieces = [v[np.unique(ids[[0, 1, n - 2, n - 1]])]] + _wedge_pieces(v, ids, list(range(1, n - 1)))
    pieces += [v[np.unique(rings[i:i + 3])] for i in range(0, segs, 2)]
    return Shape(v, f, pieces, SHELL_DENSITY,
                 dict(diameter=d, height=H, wall=t, bottom=tb, handle_reach=reach + w / 2, handle_thickness=w),
                 (np.array([0, 0, H]), R - t))


def _tool(rng):
    """A hammer-like tool along x: a 16-sided handle whose end is welded into a box head's face."""
    rh = float(rng.uniform(0.009, 0.0175))
    Lh = float(rng.uniform(0.09, 0.16))
    hx, hy = float(rng.uniform(0.02, 0.04)), float(rng.uniform(0.05, 0.11))
    hz = float(rng.uniform(2 * rh + 0.008, max(2 * rh + 0.012, 0.045)))
    N = 16
    ang = 2 * np.pi * np.arange(N) / N
    circ = np.stack([rh * np.cos(ang), rh * np.sin(ang)], 1)
    cy, cz = np.array([1, -1, -1, 1]) * hy / 2, np.array([1, 1, -1, -1]) * hz / 2
    corners = [(x, y, z) for x in (Lh, Lh + hx) for y, z in zip(cy, cz)]  # 0-3 at x = Lh, 4-7 at the far end
    v = np.vstack([[[0.0, 0.0, 0.0]], np.c_[np.zeros(N), circ], np.c_[np.full(N, Lh), circ], corners])
    r0, r1, c = 1 + np.arange(N), 1 + N + np.arange(N), 1 + 2 * N
    r0n, r1n = np.roll(r0, -1), np.roll(r1, -1)
    faces = [np.stack([np.zeros(N, int), r0n, r0], 1), np.stack([r0, r0n, r1n], 1), np.stack([r0, r1n, r1], 1)]
    box = [(4, 5, 6), (4, 6, 7), (0, 4, 7), (0, 7, 3), (1, 2, 6), (1, 6, 5), (0, 1, 5), (0, 5, 4), (3, 7, 6), (3, 6, 2)]
    faces.append(c + np.array(box))
    faces.append(_ring_to_rectangle(r1, c + np.arange(4)))  # the head's face around the handle
    pieces = [v[: 1 + 2 * N], v[c:]]
    return Shape(v, np.vstack(faces), pieces, SOLID_DENSITY,
                 dict(handle_diameter=2 * rh, handle_length=Lh, head=[hx, hy, hz]))


def _packed_density(rng) -> float:
    return float(rng.uniform(*PACKED_DENSITY))


def _slab(rng):
    """A box with one graspable side and two wider than the hand (a cracker, pudding or gelatin box)."""
    t = float(rng.uniform(0.025, 0.065))
    w = float(rng.uniform(0.085, 0.16))
    length = float(rng.uniform(w, 0.22))
    v = np.array([(x, y, z) for x in (-length / 2, length / 2) for y in (-w / 2, w / 2) for z in (0.0, t)])
    hv, hf = _hull(v)
    return _solid(hv, hf, _packed_density(rng), size=[length, w, t])


def _rounded_box(rng):
    """A box whose vertical edges are rounded (a potted meat can, a Rubik's cube with worn edges); convex."""
    a = _width(rng, 0.035)
    b = float(rng.uniform(a, 0.12))
    h = float(rng.uniform(0.04, 0.12))
    r = float(rng.uniform(0.15, 0.45)) * a / 2
    ring = []
    for cx, cy, a0 in ((1, 1, 0.0), (-1, 1, 0.5), (-1, -1, 1.0), (1, -1, 1.5)):
        for f in np.linspace(0.0, 0.5, 5):
            ang = np.pi * (a0 + f)
            ring.append((cx * (b / 2 - r) + r * np.cos(ang), cy * (a / 2 - r) + r * np.sin(ang)))
    ring = np.array(ring)
    v = np.vstack([np.c_[ring, np.zeros(len(ring))], np.c_[ring, np.full(len(ring), h)]])
    hv, hf = _hull(v)
    return _solid(hv, hf, _packed_density(rng), size=[b, a, h], edge_radius=r)


def _oval_bottle(rng):
    """A squeeze bottle (the mustard bottle): a bottle whose sections are ellipses, long axis along x."""
    shape = _bottle(rng)
    ratio = float(rng.uniform(1.3, 1.9))
    d = shape.params["diameter"]
    ratio = min(ratio, 0.12 / d)  # at most 12 cm long
    scale = np.array([ratio, 1.0, 1.0])
    shape.vertices = shape.vertices * scale
    shape.pieces = [pc * scale for pc in shape.pieces]
    shape.density = _packed_density(rng)
    shape.params = {**shape.params, "length": d * ratio}
    return shape


def _plate(rng):
    """A flat tapered plate lying on its face (closed scissors, a spatula): thin, wide at one end; convex."""
    thick = float(rng.uniform(0.008, 0.018))
    length = float(rng.uniform(0.12, 0.22))
    wide, tip = float(rng.uniform(0.04, 0.085)), float(rng.uniform(0.012, 0.025))
    outline = [(0.0, -wide / 2), (0.0, wide / 2), (length, tip / 2), (length, -tip / 2)]
    v = np.array([(x, y, z) for x, y in outline for z in (0.0, thick)])
    hv, hf = _hull(v)
    return _solid(hv, hf, _packed_density(rng), length=length, width=wide, tip=tip, thickness=thick)


BUILDERS = {"box": _box, "cylinder": _cylinder, "sphere": _sphere, "capsule": _capsule, "ellipsoid": _ellipsoid,
            "bottle": _bottle, "cup": _cup, "bowl": _bowl, "mug": _mug, "tool": _tool,
            "slab": _slab, "rounded_box": _rounded_box, "oval_bottle": _oval_bottle, "plate": _plate}


# ------------------------------------------------------------------------------------------------ files


def object_rng(seed: int, stem: str) -> np.random.Generator:
    """The generator of one object, from the set's seed and the object's ``<kind>_<NN>`` alone."""
    word = int.from_bytes(hashlib.sha256(stem.encode()).digest()[:8], "little")
    return np.random.default_rng(np.random.SeedSequence([int(seed), word]))


def _fmt(x: np.ndarray) -> str:
    return "\n".join("v %.6f %.6f %.6f" % tuple(r) for r in x)


def _hull(points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Vertices and outward triangles of the convex hull of points."""
    from scipy.spatial import ConvexHull

    h = ConvexHull(points)
    keep = np.sort(h.vertices)
    remap = np.full(len(points), -1)
    remap[keep] = np.arange(len(keep))
    tri = remap[h.simplices]
    p = points[keep]
    nrm = np.cross(p[tri[:, 1]] - p[tri[:, 0]], p[tri[:, 2]] - p[tri[:, 0]])
    flip = np.einsum("ij,ij->i", nrm, h.equations[:, :3]) < 0
    tri[flip] = tri[flip][:, ::-1]
    return p, tri


def make_shape(kind: str, rng: np.random.Generator):
    """Draw one object of ``kind``; returns the shape, centred on its centre of mass, and its checked
    ``trimesh.Trimesh``."""
    import trimesh

    shape = BUILDERS[kind](rng)
    mesh = trimesh.Trimesh(shape.vertices, shape.faces, process=False)
    trimesh.repair.fix_normals(mesh)
    if not (mesh.is_watertight and mesh.is_winding_consistent and mesh.volume > 0):
        raise RuntimeError(f"generated {kind} mesh is not a closed volume")  # a bug in this module
    com = np.asarray(mesh.center_mass)
    shape.vertices = np.asarray(mesh.vertices) - com
    shape.faces = np.asarray(mesh.faces)
    shape.pieces = [pc - com for pc in shape.pieces]
    if shape.opening is not None:
        shape.opening = (shape.opening[0] - com, shape.opening[1])
    return shape, trimesh.Trimesh(shape.vertices, shape.faces, process=False)


def build_object(stem: str, seed: int, directory: str | os.PathLike) -> dict:
    """Build (or reuse) the files of ``<kind>_<NN>`` in ``directory``; returns its meta dict."""
    d = Path(directory)
    meta_path = d / "meta.json"
    if meta_path.is_file() and all((d / n).is_file() for n in ("visual.obj", "collision.obj", "model.urdf")):
        with contextlib.suppress(ValueError, OSError):
            meta = json.loads(meta_path.read_text())
            if meta.get("version") == GENERATOR_VERSION:
                return meta
    kind = kind_of(stem)
    rng = object_rng(seed, stem)
    shape, mesh = make_shape(kind, rng)
    rgb = colorsys.hsv_to_rgb(float(rng.uniform()), float(rng.uniform(0.4, 0.8)), float(rng.uniform(0.5, 0.9)))
    volume = float(mesh.volume)
    mass = float(np.clip(volume * shape.density, *MASS_RANGE))
    inertia = np.asarray(mesh.moment_inertia) * mass / volume
    d.mkdir(parents=True, exist_ok=True)
    fc = "\n".join("f %d %d %d" % tuple(t) for t in shape.faces + 1)
    atomic_write_text(d / "visual.obj", f"# activegrasp primitives v{GENERATOR_VERSION} {stem}: true surface "
                                    f"(watertight)\n{_fmt(shape.vertices)}\n{fc}\n")
    lines, base, lo, hi = [f"# activegrasp primitives v{GENERATOR_VERSION} {stem}: convex pieces"], 1, [], []
    for k, pts in enumerate(shape.pieces):
        hv, ht = _hull(pts)
        lo.append(hv.min(0)); hi.append(hv.max(0))
        lines += [f"o piece_{k:03d}", _fmt(hv), "\n".join("f %d %d %d" % tuple(t) for t in ht + base)]
        base += len(hv)
    atomic_write_text(d / "collision.obj", "\n".join(lines) + "\n")
    extents = [round(float(x), 6) for x in np.max(hi, 0) - np.min(lo, 0)]
    ix = inertia
    atomic_write_text(d / "model.urdf", f"""<?xml version="1.0"?>
<!-- activegrasp primitives v{GENERATOR_VERSION}, {stem}: visual = true surface, collision = {len(shape.pieces)} convex
     piece(s). The link origin is the centre of mass; pybullet computes the inertia from the collision shape
     (the values below, of the true solid, are used only with URDF_USE_INERTIA_FROM_FILE). -->
<robot name="{stem}">
  <link name="base_link">
    <visual>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><mesh filename="visual.obj" scale="1 1 1"/></geometry>
      <material name="{stem}"><color rgba="{rgb[0]:.3f} {rgb[1]:.3f} {rgb[2]:.3f} 1"/></material>
    </visual>
    <collision>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><mesh filename="collision.obj" scale="1 1 1"/></geometry>
    </collision>
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="{mass:.6f}"/>
      <inertia ixx="{ix[0, 0]:.6e}" ixy="{ix[0, 1]:.6e}" ixz="{ix[0, 2]:.6e}"
               iyy="{ix[1, 1]:.6e}" iyz="{ix[1, 2]:.6e}" izz="{ix[2, 2]:.6e}"/>
    </inertial>
  </link>
</robot>
""")
    meta = {"name": f"primitives/{stem}", "kind": kind, "version": GENERATOR_VERSION, "seed": int(seed),
            "extents": extents, "mass": round(mass, 6), "volume": round(volume, 9), "density": shape.density,
            "pieces": len(shape.pieces), "params": _rounded(shape.params)}
    if shape.opening is not None:
        meta["opening"] = {"center": _rounded(shape.opening[0]), "radius": round(float(shape.opening[1]), 6)}
    atomic_write_text(meta_path, json.dumps(meta, indent=1, sort_keys=True) + "\n")
    return meta


def _rounded(x):
    if isinstance(x, dict):
        return {k: _rounded(v) for k, v in x.items()}
    if isinstance(x, (list, tuple, np.ndarray)):
        return [_rounded(v) for v in x]
    return round(float(x), 6) + 0.0  # no "-0.0"


def cache_key(seed: int, per_kind: int) -> str:
    """Short hash of what the files depend on: generator version, seed, objects per kind."""
    return hashlib.sha256(f"v{GENERATOR_VERSION}-seed{int(seed)}-per{int(per_kind)}".encode()).hexdigest()[:12]


# ------------------------------------------------------------------------------------------------ the set


class PrimitiveObjectSet(ObjectSet):
    """``per_kind`` generated objects of each of ``kinds`` (default :data:`KINDS`), named ``primitives/<kind>_<NN>``, built
    lazily (or all at once with :meth:`build_all`) into ``<cache_dir>/primitives/<key>/``.

    ``cache_dir`` defaults to ``$ACTIVEGRASP_CACHE_DIR`` or ``~/.cache/activegrasp``.
    """

    name = "primitives"

    def __init__(self, cache_dir: str | os.PathLike | None = None, per_kind: int = 40, seed: int = 0,
                 kinds: "tuple[str, ...] | list[str]" = KINDS, name: str = "primitives"):
        if int(per_kind) < 1:
            raise ValueError(f"per_kind must be >= 1, got {per_kind}")
        kinds = tuple(kinds)
        bad = [k for k in kinds if k not in ALL_KINDS]
        if bad or not kinds or len(set(kinds)) != len(kinds):
            raise ValueError(f"kinds must be distinct names among {list(ALL_KINDS)}, got {list(kinds)}")
        self.per_kind, self.seed, self.kinds, self.name = int(per_kind), int(seed), kinds, str(name)
        base = Path(cache_dir).expanduser() if cache_dir is not None else default_cache_dir()
        # An object's files depend only on (seed, per_kind, its name), so sets of other kinds share the folder.
        self.root = base / "primitives" / cache_key(self.seed, self.per_kind)
        digits = max(2, len(str(self.per_kind - 1)))
        self._names = sorted(f"primitives/{k}_{i:0{digits}d}" for k in kinds for i in range(self.per_kind))
        self._meta: dict[str, dict] = {}

    def names(self) -> list[str]:
        """Sorted names, ``primitives/<kind>_<NN>``."""
        return list(self._names)

    def directory(self, name: str) -> Path:
        """The cache directory of one object (``visual.obj``, ``collision.obj``, ``model.urdf``, ``meta.json``)."""
        self._check_name(name)
        return self.root / name.split("/", 1)[1]

    def entry(self, name: str) -> dict:
        """meta.json of one object (extents, mass, kind, drawn sizes, ...), building its files if needed."""
        if name not in self._meta:
            self._meta[name] = build_object(name.split("/", 1)[1], self.seed, self.directory(name))
        return self._meta[name]

    def build_all(self) -> dict[str, dict]:
        """Build (or reuse) every object's files; returns the meta dicts by name."""
        return {n: self.entry(n) for n in self._names}

    def spec(self, name: str) -> ObjectSpec:
        """Spec of one primitive (builds its files on first use)."""
        meta = self.entry(name)
        rolling = ROLLING_FRICTION if meta["kind"] in ROLLING_KINDS else 0.0
        return ObjectSpec(
            name=name, urdf_path=str(self.directory(name) / "model.urdf"), scale=1.0, mass=float(meta["mass"]),
            lateral_friction=LATERAL_FRICTION, rolling_friction=rolling, spinning_friction=rolling,
            extents=tuple(float(e) for e in meta["extents"]),  # type: ignore[arg-type]
        )


def kind_of(name: str) -> str:
    """The kind of a primitive's name: ``"primitives/cup_03"`` -> ``"cup"``."""
    m = re.fullmatch(r"(?:primitives/)?([a-z_]+?)_\d+", name)
    if not m or m.group(1) not in ALL_KINDS:
        raise ValueError(f"not a primitive name: {name!r}")
    return m.group(1)
