#!/usr/bin/env python3
"""Writes the small OpenVDB test files in tests/fixtures/vdb/ (committed; rerun only to
regenerate them). Needs pyopenvdb and numpy for the system Python:
    apt-get install python3-openvdb        (Debian 12: OpenVDB 10.0.1)
    /usr/bin/python3 scripts/make_vdb_fixtures.py
Also prints, as JSON, the facts the tests check (tests/fixtures/vdb/facts.json).

Files:
  fog_sphere.vdb   one fog volume `density`: 1 inside a sphere of radius 6 voxels, with a
                   linear falloff to 0 over 2 voxels, voxel size 0.25, translated by (1, 2, 3).
  ls_sphere.vdb    one level set `surface`: sphere radius 1.5 (world), voxel size 0.1,
                   half-width 3 voxels, centred at (0.5, 0, 0).
  multi.vdb        three grids: `temperature` (float, fog), `density` (float, fog, an
                   off-centre box with a tile: 24^3 voxels) and `vel` (vec3s); a rotated and
                   non-uniformly scaled affine transform on `density`.
  vec3.vdb         only `vel` (vec3s), to ask for as a scalar.
"""
import json
import math
import os
import sys

import numpy as np
import pyopenvdb as vdb

here = os.path.dirname(os.path.abspath(__file__))
out = os.path.join(here, "..", "tests", "fixtures", "vdb")
os.makedirs(out, exist_ok=True)


def fog_sphere():
    g = vdb.FloatGrid()
    g.name = "density"
    g.gridClass = vdb.GridClass.FOG_VOLUME
    acc = g.getAccessor()
    r, falloff = 6.0, 2.0
    n = int(r + falloff) + 1
    for i in range(-n, n + 1):
        for j in range(-n, n + 1):
            for k in range(-n, n + 1):
                d = math.sqrt(i * i + j * j + k * k)
                v = min(1.0, max(0.0, (r + falloff - d) / falloff))
                if v > 0.0:
                    acc.setValueOn((i, j, k), v)
    m = [[0.25, 0, 0, 0], [0, 0.25, 0, 0], [0, 0, 0.25, 0], [1.0, 2.0, 3.0, 1]]
    g.transform = vdb.createLinearTransform(m)
    return g


def ls_sphere():
    g = vdb.createLevelSetSphere(radius=1.5, center=(0.5, 0, 0), voxelSize=0.1, halfWidth=3.0)
    g.name = "surface"
    return g


def multi():
    t = vdb.FloatGrid()
    t.name = "temperature"
    t.gridClass = vdb.GridClass.FOG_VOLUME
    t.fill((0, 0, 0), (3, 3, 3), 300.0)
    d = vdb.FloatGrid()
    d.name = "density"
    d.gridClass = vdb.GridClass.FOG_VOLUME
    # A varying block that straddles leaf borders, plus a constant 8^3-aligned region.
    a = np.zeros((20, 12, 10), dtype=np.float32)
    for i in range(20):
        for j in range(12):
            for k in range(10):
                a[i, j, k] = 0.01 * (i + 1) + 0.1 * math.sin(0.7 * j) + 0.02 * k * k
    d.copyFromArray(a, ijk=(-5, 3, 2))
    d.fill((16, 16, 16), (31, 31, 31), 0.75)  # 2^3 leaves of a constant: may become a tile
    # Rotation about z by 30 degrees, scale (0.5, 0.25, 1), translation (-1, 0.5, 2).
    c, s = math.cos(math.pi / 6), math.sin(math.pi / 6)
    sx, sy, sz = 0.5, 0.25, 1.0
    # Row-vector convention: world = [i j k 1] * M; row r is the image of index axis r.
    m = [[c * sx, s * sx, 0, 0], [-s * sy, c * sy, 0, 0], [0, 0, sz, 0], [-1.0, 0.5, 2.0, 1]]
    d.transform = vdb.createLinearTransform(m)
    vel = vdb.Vec3SGrid()
    vel.name = "vel"
    vel.fill((0, 0, 0), (7, 7, 7), (1.0, 0.0, -1.0))
    return [t, d, vel]


def vec3_only():
    vel = vdb.Vec3SGrid()
    vel.name = "vel"
    vel.fill((0, 0, 0), (3, 3, 3), (0.5, 0.5, 0.5))
    return [vel]


def facts(grids):
    out = []
    for g in grids:
        lo, hi = g.evalActiveVoxelBoundingBox()
        out.append({
            "name": g.name,
            "value_type": g.valueTypeName,
            "class": str(g.gridClass),
            "active_voxels": g.activeVoxelCount(),
            "bbox_min": list(lo),
            "bbox_max": list(hi),
            "voxel_size": list(g.transform.voxelSize()),
        })
    return out


files = {
    "fog_sphere.vdb": [fog_sphere()],
    "ls_sphere.vdb": [ls_sphere()],
    "multi.vdb": multi(),
    "vec3.vdb": vec3_only(),
}
all_facts = {}
for name, grids in files.items():
    path = os.path.join(out, name)
    vdb.write(path, grids=grids)
    all_facts[name] = facts(grids)
    print(f"{path}: {os.path.getsize(path)} bytes", file=sys.stderr)
with open(os.path.join(out, "facts.json"), "w") as f:
    json.dump(all_facts, f, indent=1, sort_keys=True)
    f.write("\n")
print(json.dumps(all_facts, indent=1))
