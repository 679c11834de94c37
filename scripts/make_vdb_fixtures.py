#!/usr/bin/env python3
"""Writes the small OpenVDB test files in tests/fixtures/vdb/ (committed; rerun only to
regenerate them). Needs pyopenvdb and numpy for the system Python:
    apt-get install python3-openvdb        (Debian 12: OpenVDB 10.0.1)
    /usr/bin/python3 scripts/make_vdb_fixtures.py
Also prints, as JSON, the facts the tests check (tests/fixtures/vdb/facts.json).

    /usr/bin/python3 scripts/make_vdb_fixtures.py --bad
writes tests/fixtures/vdb/bad/*.vdb instead (standard library only, no pyopenvdb): each is a
committed fixture with one field changed at an offset found by walking the stream (the
crashers and lying lengths of issue 29); tests/suite/vdb.rs expects a clean error for each.
    /usr/bin/python3 scripts/make_vdb_fixtures.py --cxx
writes tiny_double.vdb, tiny_zip.vdb and tiny_raw.vdb with a small C++ program (g++ and
libopenvdb-dev), for the validator's double, zip and uncompressed paths.

Files:
  fog_sphere.vdb   one fog volume `density`: 1 inside a sphere of radius 6 voxels, with a
                   linear falloff to 0 over 2 voxels, voxel size 0.25, translated by (1, 2, 3).
  ls_sphere.vdb    one level set `surface`: sphere radius 1.5 (world), voxel size 0.1,
                   half-width 3 voxels, centred at (0.5, 0, 0).
  multi.vdb        three grids: `temperature` (float, fog), `density` (float, fog, an
                   off-centre box with a tile: 24^3 voxels) and `vel` (vec3s); a rotated and
                   non-uniformly scaled affine transform on `density`.
  vec3.vdb         only `vel` (vec3s), to ask for as a scalar.
  tiny_fog.vdb     two leaves of a ramp (float), the base of most files in bad/;
  tiny_half.vdb    the same saved as half floats.
"""
import json
import math
import os
import sys

import struct

here = os.path.dirname(os.path.abspath(__file__))
out = os.path.join(here, "..", "tests", "fixtures", "vdb")
os.makedirs(out, exist_ok=True)


def walk(b):
    """Offsets of the fields of a .vdb file of float grids (blosc or zip, active-mask
    compression), as OpenVDB reads them: a dict of name -> offset, names like
    `grid0.leaf3.size`."""
    at = {}
    p = 8 + 4 + 8 + 1 + 36

    def u32(q):
        return struct.unpack_from("<I", b, q)[0]

    def i64(q):
        return struct.unpack_from("<q", b, q)[0]

    def string(q):
        return q + 4 + u32(q)

    def metamap(q, prefix):
        at[prefix + ".count"] = q
        n = u32(q)
        q += 4
        for _ in range(n):
            name_at = q
            q = string(q)
            name = b[name_at + 4:q].decode()
            type_at = q
            q = string(q)
            at[f"{prefix}.{name}.size"] = q
            if b[type_at + 4:q] == b"__delayedload":
                at[f"{prefix}.{name}.count"] = q + 4
            q += 4 + u32(q)
        return q

    def values(q, prefix, count, active, half, vsize=4):
        at[prefix + ".meta"] = q
        m = b[q]
        q += 1
        if m in (2, 4, 5):
            q += vsize
        if m == 5:
            q += vsize
        if m in (3, 4, 5):
            q += count // 8
        n = active if m != 6 else count
        if half and n == 0:
            return q  # no values, and for half floats not even a size prefix
        if not compression & 5:
            return q + n * (2 if half else vsize)  # stored raw
        at[prefix + ".size"] = q
        size = i64(q)
        q += 8
        if size > 0 and b[q] in (1, 2):
            at[prefix + ".blosc"] = q
        return q + abs(size)

    def popcount(q, n):
        return sum(bin(x).count("1") for x in b[q:q + n])

    p = metamap(p, "file")
    at["grid_count"] = p
    grids = u32(p)
    p += 4
    for g in range(grids):
        pre = f"grid{g}"
        at[pre + ".name"] = p
        p = string(p)
        at[pre + ".type"] = p
        p = string(p)
        at[pre + ".parent"] = p
        p = string(p)
        at[pre + ".offsets"] = p
        gpos, bpos, epos = struct.unpack_from("<qqq", b, p)
        type_name = b[at[pre + ".type"] + 4:at[pre + ".parent"]].decode()
        half = type_name.endswith("_HalfFloat")
        type_name = type_name.removesuffix("_HalfFloat")
        compression = u32(gpos)
        q = gpos + 4
        q = metamap(q, pre + ".meta")
        at[pre + ".transform"] = q
        q = string(q)
        mt = b[at[pre + ".transform"] + 4:q].decode()
        q += {"AffineMap": 128, "UnitaryMap": 128, "ScaleMap": 120, "UniformScaleMap": 120,
              "ScaleTranslateMap": 144, "UniformScaleTranslateMap": 144, "TranslationMap": 24}[mt]
        vsize = {"Tree_float_5_4_3": 4, "Tree_double_5_4_3": 8}.get(type_name)
        if vsize:
            at[pre + ".buffers"] = q
            q += 4 + vsize
            at[pre + ".root.tiles"] = q
            tiles, children = struct.unpack_from("<II", b, q)
            at[pre + ".root.children"] = q + 4
            q += 8 + tiles * (13 + vsize)
            leaves = []
            for c in range(children):
                n5 = f"{pre}.node5_{c}"
                at[n5 + ".origin"] = q
                q += 12
                at[n5 + ".childmask"] = q
                cm = q
                q += 4096
                at[n5 + ".valuemask"] = q
                q = values(q + 4096, n5 + ".values", 32768, popcount(q, 4096), half, vsize)
                for i in range(32768):
                    if not b[cm + i // 8] >> (i % 8) & 1:
                        continue
                    n4 = f"{n5}.node4_{i}"
                    at[n4 + ".childmask"] = q
                    cm4 = q
                    q = values(q + 1024, n4 + ".values", 4096, popcount(q + 512, 512), half, vsize)
                    for j in range(4096):
                        if b[cm4 + j // 8] >> (j % 8) & 1:
                            leaves.append(popcount(q, 64))
                            q += 64
            at[pre + ".topology_end"] = q
            for k, active in enumerate(leaves):
                at[f"{pre}.leaf{k}.mask"] = q
                q = values(q + 64, f"{pre}.leaf{k}", 512, active, half, vsize)
        p = epos
    return at


def make_bad():
    """The crashers and lying lengths as committed fixtures (one field each)."""
    bad = os.path.join(out, "bad")
    os.makedirs(bad, exist_ok=True)
    cases = []

    def case(src, name, what, edits):
        b = bytearray(open(os.path.join(out, src), "rb").read())
        for off, fmt, value in edits:
            struct.pack_into(fmt, b, off, value)
        cases.append((name, src, what))
        with open(os.path.join(bad, name + ".vdb"), "wb") as f:
            f.write(b)

    fog = open(os.path.join(out, "fog_sphere.vdb"), "rb").read()
    f = walk(fog)
    # The two measured in issue 29: a leaf's blosc size prefix (byte 78718, 693 -> -4096)
    # and the grid's class string length (byte 151 -> 0x40000000).
    assert f["grid0.leaf4.size"] == 78718 and f["grid0.meta.class.size"] == 151, f
    case("fog_sphere.vdb", "leaf_size_negative", "leaf 4's blosc size prefix 693 -> -4096",
         [(78718, "<q", -4096)])
    case("fog_sphere.vdb", "class_length_1g", "the class string's length -> 0x40000000",
         [(151, "<I", 0x40000000)])
    # The rest change a two-leaf grid (13 KB) at the same kinds of field.
    tiny = open(os.path.join(out, "tiny_fog.vdb"), "rb").read()
    t = walk(tiny)
    T = "tiny_fog.vdb"
    case(T, "leaf_size_huge", "leaf 0's blosc size prefix -> 2^40",
         [(t["grid0.leaf0.size"], "<q", 1 << 40)])
    case(T, "leaf_size_past_grid", "leaf 1's blosc size prefix -> 1 byte past the grid",
         [(t["grid0.leaf1.size"], "<q", len(tiny) - t["grid0.leaf1.size"] - 8 + 1)])
    blosc = t["grid0.leaf0.blosc"]
    case(T, "blosc_cbytes", "leaf 0's blosc header: compressed bytes + 4096",
         [(blosc + 12, "<I", struct.unpack_from("<I", tiny, blosc + 12)[0] + 4096)])
    case(T, "blosc_nbytes", "leaf 0's blosc header: 1 MiB uncompressed",
         [(blosc + 4, "<I", 1 << 20)])
    case(T, "blosc_block_start", "leaf 0's blosc block 0 start -> 0x7fffff00",
         [(blosc + 16, "<I", 0x7FFFFF00)])
    first_block = struct.unpack_from("<I", tiny, blosc + 16)[0]
    case(T, "blosc_split_size", "leaf 0's blosc block 0, split 0 size -> 0x7fffffff",
         [(blosc + first_block, "<i", 0x7FFFFFFF)])
    case(T, "name_length_4g", "the grid descriptor's name length -> 0xfffffff0",
         [(t["grid0.name"], "<I", 0xFFFFFFF0)])
    case(T, "file_meta_count", "the file metadata count -> 0xffffffff",
         [(t["file.count"], "<I", 0xFFFFFFFF)])
    case(T, "grid_count", "the grid count -> 0x7fffffff", [(t["grid_count"], "<I", 0x7FFFFFFF)])
    case(T, "delayed_load_count", "the delayed-load leaf count -> 0xfffffff0",
         [(t["grid0.meta.file_delayed_load.count"], "<I", 0xFFFFFFF0)])
    case(T, "grid_meta_count", "the grid metadata count -> 0x10000000",
         [(t["grid0.meta.count"], "<I", 0x10000000)])
    case(T, "root_children", "the root child count -> 0xffffffff",
         [(t["grid0.root.children"], "<I", 0xFFFFFFFF)])
    case(T, "root_tiles", "the root tile count -> 0x01000000",
         [(t["grid0.root.tiles"], "<I", 0x01000000)])
    case(T, "internal_child_mask", "the internal node's child mask: all 32768 children",
         [(t["grid0.node5_0.childmask"] + 8 * k, "<Q", (1 << 64) - 1) for k in range(512)])
    case(T, "node5_values_negative",
         "the internal node's value size prefix -> -2^20 (0 active values)",
         [(t["grid0.node5_0.values.size"], "<q", -1 << 20)])
    case(T, "node4_values_negative",
         "the 4-level node's value size prefix -> -1000000 (0 active values)",
         [(t["grid0.node5_0.node4_0.values.size"], "<q", -1000000)])
    case(T, "end_offset", "the grid's end offset -> past the file",
         [(t["grid0.offsets"] + 16, "<q", len(tiny) + 1000)])
    case(T, "offsets_swapped", "the grid's block offset before its grid offset",
         [(t["grid0.offsets"] + 8, "<q", 10)])
    case(T, "leaf_meta_byte", "leaf 1's compression metadata byte -> 0x7f",
         [(t["grid0.leaf1.meta"], "<B", 0x7F)])
    case(T, "leaf_mask_bits", "leaf 1's buffer value mask: 64 fewer voxels active",
         [(t["grid0.leaf1.mask"], "<Q", 0)])
    case(T, "vec3i_meta_size", "file_bbox_max (vec3i) declares 0x7fffffff bytes",
         [(t["grid0.meta.file_bbox_max.size"], "<I", 0x7FFFFFFF)])
    case(T, "transform_type", "the transform type's first letter (an unknown map)",
         [(t["grid0.transform"] + 4, "<B", ord("X"))])
    case(T, "compression_flags", "the grid's compression flags -> 0xff",
         [(t["grid0.offsets"] + 24, "<I", 0xFF)])
    # Found by the fuzz loop: OpenVDB reads the tree as half floats when this entry's
    # asBool() is true, whatever its type ("bool" -> "b/ol": unknown type, 1 byte, true).
    flag = t["grid0.meta.is_saved_as_half_float.size"]
    case(T, "half_meta_type", "is_saved_as_half_float's type bool -> b/ol (found by fuzzing)",
         [(flag - 3, "<B", ord("/"))])
    case(T, "half_meta_true", "is_saved_as_half_float -> 1 in a full-precision grid",
         [(flag + 4, "<B", 1)])
    half = open(os.path.join(out, "tiny_half.vdb"), "rb").read()
    h = walk(half)
    case("tiny_half.vdb", "half_leaf_size_negative",
         "a half-float grid's leaf 0 size prefix -> -2048 (float size, not half)",
         [(h["grid0.leaf0.size"], "<q", -2048)])
    for src, name, what, key, value in [
        ("tiny_double.vdb", "double_leaf_size_negative",
         "a double grid's leaf 1 size prefix -> -8192 (not its 4096 bytes)", "grid0.leaf1.size", -8192),
        ("tiny_zip.vdb", "zip_leaf_size_huge", "a zip grid's leaf 0 size prefix -> 2^40",
         "grid0.leaf0.size", 1 << 40),
    ]:
        w = walk(open(os.path.join(out, src), "rb").read())
        case(src, name, what, [(w[key], "<q", value)])
    with open(os.path.join(bad, "README.md"), "w") as fh:
        fh.write("# Corrupt .vdb fixtures\n\nMade by `/usr/bin/python3 scripts/make_vdb_fixtures.py --bad` "
                 "from the fixtures one directory up; each changes one field. tests/suite/vdb.rs runs "
                 "`volbatch info`, `render` and `convert` on each and expects a clean input error "
                 "(exit code 3).\n\n| file | from | what is changed |\n| --- | --- | --- |\n")
        for name, src, what in cases:
            fh.write(f"| {name}.vdb | {src} | {what} |\n")
    print(f"{len(cases)} files in {bad}", file=sys.stderr)


CXX_WRITER = r"""
#include <openvdb/openvdb.h>
#include <openvdb/io/File.h>
#include <cstdint>
// Two leaves of the tiny ramp as a double grid and as float grids saved with zip and with
// no data compression (what pyopenvdb cannot write).
template <typename GridT> typename GridT::Ptr ramp() {
    auto g = GridT::create(0);
    g->setName("density");
    g->setGridClass(openvdb::GRID_FOG_VOLUME);
    g->setTransform(openvdb::math::Transform::createLinearTransform(0.5));
    auto acc = g->getAccessor();
    for (int i = 0; i < 16; ++i)
        for (int j = 0; j < 8; ++j)
            for (int k = 0; k < 8; ++k) acc.setValueOn(openvdb::Coord(i, j, k), 0.05 + 0.01 * i + 0.002 * j * k);
    return g;
}
template <typename GridT> void write(const char *path, uint32_t compression) {
    openvdb::io::File f(path);
    f.setCompression(compression);
    auto g = ramp<GridT>();
    // OpenVDB never zips fog volumes or level sets: the zip file's grid is of class unknown.
    if (compression & openvdb::io::COMPRESS_ZIP) g->setGridClass(openvdb::GRID_UNKNOWN);
    f.write(openvdb::GridPtrVec{g});
    f.close();
}
int main(int, char **argv) {
    openvdb::initialize();
    std::string dir = argv[1];
    write<openvdb::DoubleGrid>((dir + "/tiny_double.vdb").c_str(), openvdb::io::COMPRESS_BLOSC | openvdb::io::COMPRESS_ACTIVE_MASK);
    write<openvdb::FloatGrid>((dir + "/tiny_zip.vdb").c_str(), openvdb::io::COMPRESS_ZIP | openvdb::io::COMPRESS_ACTIVE_MASK);
    write<openvdb::FloatGrid>((dir + "/tiny_raw.vdb").c_str(), openvdb::io::COMPRESS_ACTIVE_MASK);
}
"""


def make_cxx():
    """tiny_double.vdb, tiny_zip.vdb and tiny_raw.vdb through OpenVDB's C++ API (g++ and
    libopenvdb-dev; pyopenvdb has no DoubleGrid and no compression setting)."""
    import subprocess
    import tempfile
    with tempfile.TemporaryDirectory() as tmp:
        src = os.path.join(tmp, "w.cc")
        with open(src, "w") as f:
            f.write(CXX_WRITER)
        exe = os.path.join(tmp, "w")
        subprocess.run(["g++", "-std=c++17", "-O1", src, "-o", exe, "-lopenvdb", "-ltbb",
                        "-lImath"], check=True)
        subprocess.run([exe, out], check=True)
    for name in ["tiny_double.vdb", "tiny_zip.vdb", "tiny_raw.vdb"]:
        print(f"{name}: {os.path.getsize(os.path.join(out, name))} bytes", file=sys.stderr)


if "--bad" in sys.argv:
    make_bad()
    sys.exit(0)
if "--cxx" in sys.argv:
    make_cxx()
    sys.exit(0)

import numpy as np  # noqa: E402
import pyopenvdb as vdb  # noqa: E402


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


def tiny(grid_type, half=False):
    """Two leaves of a smooth ramp (16 x 8 x 8 voxels), small enough to mutate and commit
    many times: the float and half-float variants of the validator's paths (pyopenvdb has
    no DoubleGrid)."""
    g = grid_type()
    g.name = "density"
    g.gridClass = vdb.GridClass.FOG_VOLUME
    g.saveFloatAsHalf = half
    acc = g.getAccessor()
    for i in range(16):
        for j in range(8):
            for k in range(8):
                acc.setValueOn((i, j, k), 0.05 + 0.01 * i + 0.002 * j * k)
    g.transform = vdb.createLinearTransform(voxelSize=0.5)
    return g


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
    "tiny_fog.vdb": [tiny(vdb.FloatGrid)],
    "tiny_half.vdb": [tiny(vdb.FloatGrid, half=True)],
}
# `make_vdb_fixtures.py NAME.vdb ...` writes only those files (the others keep their bytes).
only = [a for a in sys.argv[1:] if a.endswith(".vdb")]
facts_path = os.path.join(out, "facts.json")
all_facts = json.load(open(facts_path)) if only and os.path.exists(facts_path) else {}
for name, grids in files.items():
    if only and name not in only:
        continue
    path = os.path.join(out, name)
    vdb.write(path, grids=grids)
    all_facts[name] = facts(grids)
    print(f"{path}: {os.path.getsize(path)} bytes", file=sys.stderr)
with open(facts_path, "w") as f:
    json.dump(all_facts, f, indent=1, sort_keys=True)
    f.write("\n")
print(json.dumps(all_facts, indent=1))
