#!/usr/bin/env python3
"""Writes the small generated VTK fixtures in tests/fixtures/vtk/ and, for each, what VTK's
own reader reports (tests/fixtures/vtk/expected.json), so `cargo test` needs no Python.

Run with the venv from scripts/setup:  "$(scripts/setup)/bin/python" scripts/make_vtk_fixtures.py

Covers what the real files in ../shared/data/vtk do not: legacy ASCII/BINARY, versions
1.0..5.1 (ASPECT_RATIO and SPACING), every legacy scalar type, 1-4 components, LOOKUP_TABLE
blocks, POINT_DATA + CELL_DATA, FIELD arrays; .vti in ascii / binary / appended raw /
appended base64, no compression / zlib / lz4 / lzma, UInt32/UInt64 headers, Little/BigEndian,
a Direction matrix, a WholeExtent not at 0, Int8..Float64, NaN/Inf; .pvti written by VTK's
parallel writer (pieces with and without ghost levels); and bad files.

expected.json, per good fixture: dims, extent, spacing, origin, direction (row-major),
active point scalars, and per array (point/cell): VTK type, components, GetRange(c), and
all values (tuples flattened, x fastest; integers exact, as JSON integers). Non-finite values are the strings "NaN",
"Infinity", "-Infinity". Value lists are stored once under "values" and referred to by key. Bad fixtures list a
substring the error must contain.
"""
import hashlib
import json
import math
import os
import struct

import numpy as np
import vtk
from vtk.util.numpy_support import numpy_to_vtk, vtk_to_numpy

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
OUT = os.path.join(REPO, "tests", "fixtures", "vtk")
DIMS = (4, 3, 5)          # points per axis of the small grids
NP = DIMS[0] * DIMS[1] * DIMS[2]
CDIMS = (3, 2, 4)         # cells per axis
NC = CDIMS[0] * CDIMS[1] * CDIMS[2]

NP_TYPES = {
    "Int8": np.int8, "UInt8": np.uint8, "Int16": np.int16, "UInt16": np.uint16,
    "Int32": np.int32, "UInt32": np.uint32, "Int64": np.int64, "UInt64": np.uint64,
    "Float32": np.float32, "Float64": np.float64,
}


def num(x):
    x = float(x)
    if math.isnan(x):
        return "NaN"
    if math.isinf(x):
        return "Infinity" if x > 0 else "-Infinity"
    return x


def ramp(dtype, n, comps=1, seed=0):
    """Values covering the type's extremes (so a type mix-up shows), deterministic."""
    info = np.iinfo(dtype) if np.issubdtype(dtype, np.integer) else None
    idx = np.arange(n * comps, dtype=np.int64)
    if info is not None:
        span = int(info.max) - int(info.min)
        vals = [int(info.min) + (int(i) * 7919 + seed * 104729) % (span + 1) for i in idx]
        vals[0], vals[-1] = int(info.min), int(info.max)
        return np.array(vals, dtype=object).astype(dtype)
    v = (idx.astype(np.float64) - n * comps / 3.0) * (1.0 / 3.0 + seed) * 1.0e-3
    v[1] = 1.0e30 if dtype == np.float32 else 1.0e300
    v[2] = -1.0e-30 if dtype == np.float32 else -1.0e-300
    return v.astype(dtype)


def vtk_array(name, values, comps=1):
    a = numpy_to_vtk(np.ascontiguousarray(values).reshape(-1, comps) if comps > 1 else
                     np.ascontiguousarray(values), deep=1)
    a.SetName(name)
    return a


def image(dims=DIMS, origin=(0.5, -1.25, 2.0), spacing=(0.5, 0.25, 2.0), extent=None):
    img = vtk.vtkImageData()
    if extent:
        img.SetExtent(*extent)
    else:
        img.SetDimensions(*dims)
    img.SetOrigin(*origin)
    img.SetSpacing(*spacing)
    return img


def facts_of(img):
    d = img.GetDirectionMatrix()
    out = {
        "dims": list(img.GetDimensions()),
        "extent": list(img.GetExtent()),
        "spacing": [num(v) for v in img.GetSpacing()],
        "origin": [num(v) for v in img.GetOrigin()],
        "direction": [[d.GetElement(r, c) for c in range(3)] for r in range(3)],
        "active_scalars": img.GetPointData().GetScalars().GetName()
        if img.GetPointData().GetScalars() is not None else None,
        "point_arrays": [],
        "cell_arrays": [],
    }
    for key, fd in (("point_arrays", img.GetPointData()), ("cell_arrays", img.GetCellData())):
        for a in range(fd.GetNumberOfArrays()):
            arr = fd.GetAbstractArray(a)
            # volbatch leaves out the ghost marks of .pvti pieces (the assembled image has no
            # ghosts; VTK's reader keeps the marks of whichever piece it took a point from).
            if not isinstance(arr, vtk.vtkDataArray) or arr.GetName() == "vtkGhostType":
                continue
            ncomp = arr.GetNumberOfComponents()
            integer = arr.GetDataType() not in (vtk.VTK_FLOAT, vtk.VTK_DOUBLE)
            out[key].append({
                "name": arr.GetName(),
                "type": arr.GetDataTypeAsString(),
                "components": ncomp,
                "tuples": arr.GetNumberOfTuples(),
                "range": [[num(v) for v in arr.GetRange(c)] for c in range(ncomp)],
                "values": intern([int(v) if integer else num(v)
                                  for v in vtk_to_numpy(arr).reshape(-1).tolist()]),
            })
    return out


def read_back(path):
    if path.endswith(".pvti"):
        r = vtk.vtkXMLPImageDataReader()
    elif path.endswith(".vti"):
        r = vtk.vtkXMLImageDataReader()
    else:
        r = vtk.vtkStructuredPointsReader()
        r.ReadAllScalarsOn()
        r.ReadAllVectorsOn()
        r.ReadAllFieldsOn()
        r.ReadAllColorScalarsOn()
        r.ReadAllTCoordsOn()
        r.ReadAllNormalsOn()
        r.ReadAllTensorsOn()
    r.SetFileName(path)
    r.Update()
    img = r.GetOutput()
    assert img is not None and img.GetNumberOfPoints() > 0, f"VTK cannot read {path}"
    return img


expected = {"vtk_version": vtk.vtkVersion.GetVTKVersion(), "good": {}, "bad": {}, "values": {}}


def intern(values):
    """Stores a value list once in expected["values"]; arrays refer to it by key (many
    fixtures hold the same arrays in different encodings)."""
    key = hashlib.sha256(json.dumps(values).encode()).hexdigest()[:16]
    expected["values"][key] = values
    return key


def record(name):
    expected["good"][name] = facts_of(read_back(os.path.join(OUT, name)))


# ---------------------------------------------------------------------------------------
# XML .vti written by vtkXMLImageDataWriter
# ---------------------------------------------------------------------------------------

def all_types_image(extent=None, direction=None):
    img = image(extent=extent)
    pd = img.GetPointData()
    for i, (tname, dt) in enumerate(NP_TYPES.items()):
        pd.AddArray(vtk_array(tname, ramp(dt, NP, seed=i)))
    special = ramp(np.float32, NP, seed=3)
    special[5], special[6], special[7] = np.nan, np.inf, -np.inf
    pd.AddArray(vtk_array("Float32_nonfinite", special))
    pd.AddArray(vtk_array("Vec3", ramp(np.float64, NP, 3, seed=4), 3))
    pd.SetActiveScalars("Float32")
    cd = img.GetCellData()
    cd.AddArray(vtk_array("cell_Int16", ramp(np.int16, NC, seed=5)))
    cd.AddArray(vtk_array("cell_Float64", ramp(np.float64, NC, seed=6)))
    if direction is not None:
        img.SetDirectionMatrix(*direction)
    return img


def write_vti(name, img, mode, compressor="none", header="UInt32", order="Little", raw=True):
    w = vtk.vtkXMLImageDataWriter()
    w.SetFileName(os.path.join(OUT, name))
    w.SetInputData(img)
    {"ascii": w.SetDataModeToAscii, "binary": w.SetDataModeToBinary,
     "appended": w.SetDataModeToAppended}[mode]()
    w.SetEncodeAppendedData(0 if raw else 1)
    {"none": w.SetCompressorTypeToNone, "zlib": w.SetCompressorTypeToZLib,
     "lz4": w.SetCompressorTypeToLZ4, "lzma": w.SetCompressorTypeToLZMA}[compressor]()
    if compressor != "none":
        w.SetBlockSize(256)  # several blocks even in these tiny arrays
    {"UInt32": w.SetHeaderTypeToUInt32, "UInt64": w.SetHeaderTypeToUInt64}[header]()
    {"Little": w.SetByteOrderToLittleEndian, "Big": w.SetByteOrderToBigEndian}[order]()
    assert w.Write() == 1, name
    record(name)


def make_vti():
    base = all_types_image()
    write_vti("xml_ascii.vti", base, "ascii")
    for mode, raw in (("binary", True), ("appended", True), ("appended", False)):
        tag = mode if mode == "binary" else ("appended_raw" if raw else "appended_b64")
        for comp in ("none", "zlib", "lz4", "lzma"):
            for header in ("UInt32", "UInt64"):
                for order in ("Little", "Big"):
                    name = f"xml_{tag}_{comp}_{header.lower()}_{order.lower()}.vti"
                    write_vti(name, base, mode, comp, header, order, raw)
    # Oriented volume: 90 degrees about z, then a tilt about x (columns are the axis directions).
    c, s = math.cos(0.3), math.sin(0.3)
    rz = np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])
    rx = np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])
    m = rx @ rz
    write_vti("xml_direction.vti", all_types_image(direction=list(m.reshape(-1))),
              "appended", "zlib")
    write_vti("xml_extent.vti", all_types_image(extent=(2, 5, -1, 1, 10, 14)), "appended",
              "zlib", raw=False)
    write_vti("xml_extent_direction_ascii.vti",
              all_types_image(extent=(-3, 0, 4, 6, 1, 5), direction=list(m.reshape(-1))),
              "ascii")


def write_pvti(name, source, pieces, ghost, mode, compressor, raw=False):
    """A .pvti and its pieces, written by VTK's parallel writer from a streaming source (each
    piece its own extent plus `ghost` layers); `raw`: appended data not base64-encoded."""
    w = vtk.vtkXMLPImageDataWriter()
    w.SetEncodeAppendedData(not raw)
    w.SetFileName(os.path.join(OUT, name))
    w.SetInputConnection(source.GetOutputPort())
    w.SetNumberOfPieces(pieces)
    w.SetStartPiece(0)
    w.SetEndPiece(pieces - 1)
    w.SetGhostLevel(ghost)
    {"ascii": w.SetDataModeToAscii, "binary": w.SetDataModeToBinary,
     "appended": w.SetDataModeToAppended}[mode]()
    {"none": w.SetCompressorTypeToNone, "zlib": w.SetCompressorTypeToZLib,
     "lz4": w.SetCompressorTypeToLZ4}[compressor]()
    assert w.Write() == 1, name
    record(name)


def make_pvti():
    # VTK's wavelet, a double array computed from it, and both as cell data too.
    wave = vtk.vtkRTAnalyticSource()
    wave.SetWholeExtent(-3, 6, 2, 8, 0, 4)
    calc = vtk.vtkArrayCalculator()
    calc.SetInputConnection(wave.GetOutputPort())
    calc.AddScalarArrayName("RTData")
    calc.SetFunction("RTData*2-7")
    calc.SetResultArrayName("twice")
    calc.SetResultArrayType(vtk.VTK_DOUBLE)
    cells = vtk.vtkPointDataToCellData()
    cells.SetInputConnection(calc.GetOutputPort())
    cells.PassPointDataOn()
    write_pvti("pvti_ghost_appended_zlib.pvti", cells, 4, 1, "appended", "zlib")
    # Raw appended blocks: pieces read by bricks in place (volume::paged).
    write_pvti("pvti_ghost_raw_lz4.pvti", cells, 4, 1, "appended", "lz4", raw=True)
    placed = vtk.vtkImageChangeInformation()
    placed.SetInputConnection(wave.GetOutputPort())
    placed.SetOutputOrigin(0.5, -1.25, 2.0)
    placed.SetOutputSpacing(0.5, 0.25, 2.0)
    write_pvti("pvti_pieces_ascii.pvti", placed, 3, 0, "ascii", "none")


# ---------------------------------------------------------------------------------------
# Legacy .vtk: VTK's writer (version 5.1 and 4.2 spellings) and hand-written text
# ---------------------------------------------------------------------------------------

LEGACY_TYPES = [  # (legacy name, vtk array class, numpy type)
    ("unsigned_char", vtk.vtkUnsignedCharArray, np.uint8),
    ("char", vtk.vtkSignedCharArray, np.int8),
    ("short", vtk.vtkShortArray, np.int16),
    ("unsigned_short", vtk.vtkUnsignedShortArray, np.uint16),
    ("int", vtk.vtkIntArray, np.int32),
    ("unsigned_int", vtk.vtkUnsignedIntArray, np.uint32),
    ("long", vtk.vtkLongArray, np.int64),
    ("unsigned_long", vtk.vtkUnsignedLongArray, np.uint64),
    ("float", vtk.vtkFloatArray, np.float32),
    ("double", vtk.vtkDoubleArray, np.float64),
]


def typed(cls, name, values, comps=1):
    a = cls()
    a.SetName(name)
    a.SetNumberOfComponents(comps)
    a.SetNumberOfTuples(len(values) // comps)
    for i, v in enumerate(values):
        a.SetValue(i, v.item() if hasattr(v, "item") else v)
    return a


def write_legacy(name, img, binary, version=None):
    w = vtk.vtkStructuredPointsWriter()
    w.SetFileName(os.path.join(OUT, name))
    w.SetInputData(img)
    if binary:
        w.SetFileTypeToBinary()
    else:
        w.SetFileTypeToASCII()
    if version is not None:
        w.SetFileVersion(version)
    assert w.Write() == 1, name
    record(name)


def make_legacy_written():
    for lname, cls, dt in LEGACY_TYPES:
        for binary in (True, False):
            img = image()
            vals = ramp(dt, NP, seed=1)
            if dt in (np.float32, np.float64):
                vals[3], vals[4], vals[8] = np.nan, np.inf, -np.inf
            img.GetPointData().SetScalars(typed(cls, "values", vals))
            enc = "binary" if binary else "ascii"
            write_legacy(f"legacy_{lname}_{enc}.vtk", img, binary)
    # Several arrays (scalars with 2..4 components, vectors, FIELD arrays) + cell data,
    # in both encodings and in the 4.2 spelling.
    for binary in (True, False):
        for version in (None, 42):
            img = image()
            pd = img.GetPointData()
            pd.SetScalars(typed(vtk.vtkFloatArray, "density", ramp(np.float32, NP, seed=2)))
            pd.SetVectors(typed(vtk.vtkDoubleArray, "velocity", ramp(np.float64, NP, 3, 3), 3))
            pd.AddArray(typed(vtk.vtkUnsignedShortArray, "labels", ramp(np.uint16, NP, 1, 4)))
            pd.AddArray(typed(vtk.vtkShortArray, "pair", ramp(np.int16, NP, 2, 5), 2))
            pd.AddArray(typed(vtk.vtkUnsignedCharArray, "rgba", ramp(np.uint8, NP, 4, 6), 4))
            cd = img.GetCellData()
            cd.SetScalars(typed(vtk.vtkIntArray, "material", ramp(np.int32, NC, seed=7)))
            cd.AddArray(typed(vtk.vtkDoubleArray, "pressure", ramp(np.float64, NC, seed=8)))
            enc = "binary" if binary else "ascii"
            ver = "51" if version is None else "42"
            write_legacy(f"legacy_multi_{enc}_v{ver}.vtk", img, binary, version)


def fmt(v):
    return repr(float(v)) if isinstance(v, (float, np.floating)) else str(int(v))


def hand(name, text):
    with open(os.path.join(OUT, name), "w") as fh:
        fh.write(text)
    record(name)


def make_legacy_hand():
    d = DIMS
    vals = " ".join(str(i % 251) for i in range(NP))
    # Version 1.0, ASPECT_RATIO before ORIGIN (as ironProt.vtk), default lookup table.
    hand("legacy_v1_aspect_ratio.vtk",
         "# vtk DataFile Version 1.0\nhand written\nASCII\nDATASET STRUCTURED_POINTS\n"
         f"DIMENSIONS {d[0]} {d[1]} {d[2]}\nASPECT_RATIO 0.5 2 1.5\nORIGIN -1 2.5 3\n"
         f"POINT_DATA {NP}\nSCALARS scalars unsigned_char\nLOOKUP_TABLE default\n{vals}\n")
    # Version 2.0: SCALARS with components, a named lookup table and its LOOKUP_TABLE block,
    # CELL_DATA before POINT_DATA, ORIGIN before DIMENSIONS, CRLF line ends, extra blanks.
    two = " ".join(f"{i * 0.5} {-i}" for i in range(NP))
    lut = "\n".join("0 0 0 1" if i % 2 else "1 0.5 0.25 1" for i in range(4))
    cells = " ".join(str(100 - i) for i in range(NC))
    text = ("# vtk DataFile Version 2.0\nhand written 2\nASCII\n\nDATASET STRUCTURED_POINTS\n"
            f"ORIGIN 0 0 0\nDIMENSIONS {d[0]} {d[1]} {d[2]}\nSPACING 1 1 1\n"
            f"CELL_DATA {NC}\nSCALARS cellval short\nLOOKUP_TABLE default\n{cells}\n"
            f"POINT_DATA {NP}\nSCALARS two double 2\nLOOKUP_TABLE mytable\n{two}\n"
            f"LOOKUP_TABLE mytable 4\n{lut}\n"
            f"SCALARS second int\nLOOKUP_TABLE default\n{vals}\n")
    hand("legacy_v2_components_lut_crlf.vtk", text.replace("\n", "\r\n"))
    # Version 3.0, SCALARS with 3 and 4 components, no LOOKUP_TABLE line, VECTORS.
    three = " ".join(f"{i} {i + 1} {i + 2}" for i in range(NP))
    four = " ".join(f"{i % 7} {i % 5} {i % 3} {i % 2}" for i in range(NP))
    vec = " ".join(f"{i * 0.25} 0 {-i * 0.125}" for i in range(NP))
    hand("legacy_v3_components.vtk",
         "# vtk DataFile Version 3.0\nv3\nASCII\nDATASET STRUCTURED_POINTS\n"
         f"DIMENSIONS {d[0]} {d[1]} {d[2]}\nSPACING 1 1 1\nORIGIN 0 0 0\n"
         f"POINT_DATA {NP}\nSCALARS three float 3\nLOOKUP_TABLE default\n{three}\n"
         f"SCALARS four unsigned_char 4\nLOOKUP_TABLE default\n{four}\n"
         f"VECTORS vec float\n{vec}\n")
    # ASCII NaN/Inf as VTK's writer spells them.
    nf = ["nan" if i == 1 else "inf" if i == 2 else "-inf" if i == 3 else str(i * 0.5)
          for i in range(NP)]
    hand("legacy_ascii_nonfinite.vtk",
         "# vtk DataFile Version 4.0\nnf\nASCII\nDATASET STRUCTURED_POINTS\n"
         f"DIMENSIONS {d[0]} {d[1]} {d[2]}\nSPACING 1 1 1\nORIGIN 0 0 0\n"
         f"POINT_DATA {NP}\nSCALARS v float 1\nLOOKUP_TABLE default\n{' '.join(nf)}\n")


# ---------------------------------------------------------------------------------------
# Bad files
# ---------------------------------------------------------------------------------------

def bad(name, data, must_contain):
    mode = "wb" if isinstance(data, bytes) else "w"
    with open(os.path.join(OUT, name), mode) as fh:
        fh.write(data)
    expected["bad"][name] = must_contain


def make_bad():
    with open(os.path.join(OUT, "legacy_float_binary.vtk"), "rb") as fh:
        good = fh.read()
    bad("bad_truncated_legacy.vtk", good[: len(good) - 37], "truncated")
    with open(os.path.join(OUT, "xml_appended_raw_zlib_uint32_little.vti"), "rb") as fh:
        good_vti = fh.read()
    bad("bad_truncated_appended.vti", good_vti[: len(good_vti) * 2 // 3], "truncated")
    with open(os.path.join(OUT, "xml_binary_none_uint32_little.vti"), "rb") as fh:
        good_b = fh.read()
    bad("bad_truncated_xml.vti", good_b[: len(good_b) // 2], "truncated")
    d = DIMS
    vals = " ".join("1" for _ in range(NP))
    bad("bad_dims_mismatch.vtk",
        "# vtk DataFile Version 3.0\nmismatch\nASCII\nDATASET STRUCTURED_POINTS\n"
        f"DIMENSIONS {d[0]} {d[1]} {d[2] + 1}\nSPACING 1 1 1\nORIGIN 0 0 0\n"
        f"POINT_DATA {NP}\nSCALARS s unsigned_char\nLOOKUP_TABLE default\n{vals}\n",
        "POINT_DATA")
    bad("bad_short_data.vtk",
        "# vtk DataFile Version 3.0\nshort\nASCII\nDATASET STRUCTURED_POINTS\n"
        f"DIMENSIONS {d[0]} {d[1]} {d[2]}\nSPACING 1 1 1\nORIGIN 0 0 0\n"
        f"POINT_DATA {NP}\nSCALARS s unsigned_char\nLOOKUP_TABLE default\n"
        + " ".join("1" for _ in range(NP - 5)) + "\n", "truncated")
    bad("bad_huge_legacy.vtk",
        b"# vtk DataFile Version 3.0\nhuge\nBINARY\nDATASET STRUCTURED_POINTS\n"
        b"DIMENSIONS 10000 10000 1000\nSPACING 1 1 1\nORIGIN 0 0 0\n"
        b"POINT_DATA 100000000000\nSCALARS s unsigned_char\nLOOKUP_TABLE default\n"
        + bytes(range(64)) + b"\n", "file size")
    text = good_vti.decode("latin-1")
    huge = text.replace('WholeExtent="0 3 0 2 0 4"', 'WholeExtent="0 99999 0 99999 0 99999"')
    huge = huge.replace('Extent="0 3 0 2 0 4"', 'Extent="0 99999 0 99999 0 99999"')
    assert huge != text
    bad("bad_huge.vti", huge.encode("latin-1"), "file size")
    # A vti whose piece has fewer values than its extent needs.
    with open(os.path.join(OUT, "xml_ascii.vti")) as fh:
        asc = fh.read()
    bad("bad_count_mismatch.vti",
        asc.replace('WholeExtent="0 3 0 2 0 4"', 'WholeExtent="0 3 0 2 0 5"')
           .replace('Extent="0 3 0 2 0 4"', 'Extent="0 3 0 2 0 5"'), "values")
    sphere = vtk.vtkSphereSource()
    sphere.SetThetaResolution(4)
    sphere.SetPhiResolution(3)
    sphere.Update()
    w = vtk.vtkPolyDataWriter()
    w.SetInputData(sphere.GetOutput())
    w.SetFileName(os.path.join(OUT, "bad_polydata.vtk"))
    w.Write()
    expected["bad"]["bad_polydata.vtk"] = "only image data"
    w = vtk.vtkXMLPolyDataWriter()
    w.SetInputData(sphere.GetOutput())
    w.SetDataModeToAscii()
    w.SetFileName(os.path.join(OUT, "bad_polydata.vtp"))
    w.Write()
    expected["bad"]["bad_polydata.vtp"] = "only image data"
    bad("bad_not_vtk.vtk", "hello, I am not a VTK file\n", "not a VTK file")
    with open(os.path.join(OUT, "pvti_pieces_ascii.pvti")) as fh:
        pvti = fh.read()
    lines = pvti.splitlines(keepends=True)
    dropped = [l for l in lines if "<Piece" not in l or "_1.vti" not in l]
    assert len(dropped) == len(lines) - 1
    bad("bad_pvti_missing_piece.pvti", "".join(dropped), "no piece holds")
    bad("bad_pvti_foreign_piece.pvti",
        pvti.replace('Source="pvti_pieces_ascii_1.vti"', 'Source="pvti_ghost_appended_zlib_1.vti"'),
        "do not belong together")
    bad("bad_empty.vti", "", "empty")


def main():
    os.makedirs(OUT, exist_ok=True)
    for f in os.listdir(OUT):
        if f.endswith((".vtk", ".vti", ".pvti", ".vtp", ".json")):
            os.remove(os.path.join(OUT, f))
    make_vti()
    make_pvti()
    make_legacy_written()
    make_legacy_hand()
    make_bad()
    with open(os.path.join(OUT, "expected.json"), "w") as fh:
        json.dump(expected, fh, indent=None, separators=(",", ":"))
        fh.write("\n")
    total = sum(os.path.getsize(os.path.join(OUT, f)) for f in os.listdir(OUT))
    print(f"wrote {len(os.listdir(OUT))} files, {total} bytes, in {OUT}")


if __name__ == "__main__":
    main()
