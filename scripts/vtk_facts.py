#!/usr/bin/env python3
"""Records what VTK itself reports for the real VTK files in ../shared/data/vtk.

Writes tests/data/vtk_facts.json, which the Rust tests (tests/suite/vtk_io.rs) compare
volbatch's reader against, so `cargo test` needs no Python. Run it with the venv made by
scripts/setup:  "$(scripts/setup)/bin/python" scripts/vtk_facts.py

Per file: dims, spacing, origin, direction (row-major 3x3, as vtkImageData::GetDirectionMatrix),
extent, the active point scalars, and per point/cell array its VTK type name, components,
GetRange(c) per component, GetRange(-1) (magnitude) when it has several components, and the
tuple values at a few (i, j, k) indices counted from the start of the extent (cell indices
for cell arrays). Non-finite numbers are written as the strings "NaN", "Infinity",
"-Infinity" (JSON has no such numbers).
"""
import json
import math
import os
import sys

import vtk
from vtk.util.numpy_support import vtk_to_numpy

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
DATA = os.path.normpath(os.path.join(REPO, "..", "shared", "data", "vtk"))
FILES = ["ironProt.vtk", "carotid.vtk", "vase.vti", "vase_4comp.vti", "chombo3d_1.vti"]


def num(x):
    x = float(x)
    if math.isnan(x):
        return "NaN"
    if math.isinf(x):
        return "Infinity" if x > 0 else "-Infinity"
    return x


def read(path):
    if path.endswith(".vti"):
        r = vtk.vtkXMLImageDataReader()
    else:
        r = vtk.vtkStructuredPointsReader()
        r.ReadAllScalarsOn()
        r.ReadAllVectorsOn()
        r.ReadAllFieldsOn()
    r.SetFileName(path)
    r.Update()
    img = r.GetOutput()
    if img is None or img.GetNumberOfPoints() == 0:
        raise SystemExit(f"VTK could not read {path}")
    return img


def sample_indices(dims):
    """Corners, centre and a few fixed interior points, all inside `dims`."""
    nx, ny, nz = dims
    picks = [(0, 0, 0), (nx - 1, ny - 1, nz - 1), (nx // 2, ny // 2, nz // 2),
             (nx // 3, (2 * ny) // 3, nz // 4), ((3 * nx) // 4, ny // 5, (2 * nz) // 3),
             (nx - 1, 0, nz // 2), (1 % nx, (ny - 1) // 2, nz - 1)]
    out = []
    for p in picks:
        if p not in out:
            out.append(p)
    return out


def array_facts(arr, dims, extra_indices):
    ncomp = arr.GetNumberOfComponents()
    values = vtk_to_numpy(arr).reshape(-1, ncomp)
    f = {
        "name": arr.GetName(),
        "type": arr.GetDataTypeAsString(),
        "vtk_type": arr.GetDataType(),
        "components": ncomp,
        "tuples": arr.GetNumberOfTuples(),
        "range": [[num(v) for v in arr.GetRange(c)] for c in range(ncomp)],
    }
    if ncomp > 1:
        f["magnitude_range"] = [num(v) for v in arr.GetRange(-1)]
    samples = []
    for (i, j, k) in sample_indices(dims) + extra_indices:
        lin = i + dims[0] * (j + dims[1] * k)
        samples.append({"ijk": [i, j, k], "value": [num(v) for v in values[lin]]})
    f["samples"] = samples
    return f


def argmax_index(arr, dims):
    values = vtk_to_numpy(arr).reshape(-1, arr.GetNumberOfComponents())[:, 0]
    lin = int(values.argmax())
    return [(lin % dims[0], (lin // dims[0]) % dims[1], lin // (dims[0] * dims[1]))]


def facts(path):
    img = read(path)
    dims = list(img.GetDimensions())
    ext = list(img.GetExtent())
    cdims = [max(d - 1, 1) for d in dims]
    d = img.GetDirectionMatrix()
    out = {
        "file": os.path.basename(path),
        "dims": dims,
        "extent": ext,
        "spacing": [num(v) for v in img.GetSpacing()],
        "origin": [num(v) for v in img.GetOrigin()],
        "direction": [[d.GetElement(r, c) for c in range(3)] for r in range(3)],
        "points": img.GetNumberOfPoints(),
        "cells": img.GetNumberOfCells(),
        "active_scalars": img.GetPointData().GetScalars().GetName()
        if img.GetPointData().GetScalars() is not None else None,
        "point_arrays": [],
        "cell_arrays": [],
    }
    pd = img.GetPointData()
    for a in range(pd.GetNumberOfArrays()):
        arr = pd.GetArray(a)
        out["point_arrays"].append(array_facts(arr, dims, argmax_index(arr, dims)))
    cd = img.GetCellData()
    for a in range(cd.GetNumberOfArrays()):
        arr = cd.GetArray(a)
        out["cell_arrays"].append(array_facts(arr, cdims, argmax_index(arr, cdims)))
    return out


def main():
    if not os.path.isdir(DATA):
        sys.exit(f"no data directory {DATA}")
    result = {"vtk_version": vtk.vtkVersion.GetVTKVersion(), "files": {}}
    for name in FILES:
        result["files"][name] = facts(os.path.join(DATA, name))
    dest = os.path.join(REPO, "tests", "data", "vtk_facts.json")
    os.makedirs(os.path.dirname(dest), exist_ok=True)
    with open(dest, "w") as fh:
        json.dump(result, fh, indent=1)
        fh.write("\n")
    print(f"wrote {dest}")


if __name__ == "__main__":
    main()
