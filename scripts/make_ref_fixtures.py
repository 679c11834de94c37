#!/usr/bin/env python3
"""Writes the volume files the VTK reference scenes (scenes/ref_*.toml) read:

  tests/fixtures/ref/u8_blobs.vti   unsigned char, 48 x 40 x 36 points, spacing (0.05, 0.06, 0.04),
                                    origin (0.3, -0.2, 0.1): three Gaussian blobs and a shell,
                                    scaled to 0..255 and rounded (ironProt-like integer data).

  tests/fixtures/ref/cells_full.vti float32 cell data, 32 x 28 x 24 cells (33 x 29 x 25 points),
                                    spacing 0.05, origin (-0.8, -0.7, -0.6): a smooth field between
                                    0.25 and 1 in every cell, so data is visible up to the box's
                                    faces (a simulation output that fills its box).

Deterministic (no random numbers); called by scripts/update_refs. Run with the venv:
  "$(scripts/setup)/bin/python" scripts/make_ref_fixtures.py
"""
import os

import numpy as np
import vtk
from vtk.util.numpy_support import numpy_to_vtk

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
OUT = os.path.join(REPO, "tests", "fixtures", "ref")


def u8_blobs():
    dims = (48, 40, 36)
    spacing = (0.05, 0.06, 0.04)
    origin = (0.3, -0.2, 0.1)
    i, j, k = (np.arange(n, dtype=np.float64) for n in dims)
    z, y, x = np.meshgrid(origin[2] + spacing[2] * k, origin[1] + spacing[1] * j,
                          origin[0] + spacing[0] * i, indexing="ij")
    cx, cy, cz = (origin[a] + spacing[a] * (dims[a] - 1) / 2 for a in range(3))
    f = np.zeros_like(x)
    for (dx, dy, dz, s, amp) in [(-0.5, -0.3, 0.0, 0.35, 1.0), (0.55, 0.2, 0.1, 0.3, 0.8),
                                 (0.0, 0.55, -0.2, 0.25, 0.6)]:
        f += amp * np.exp(-((x - cx - dx) ** 2 + (y - cy - dy) ** 2 + (z - cz - dz) ** 2) / (2 * s * s))
    r = np.sqrt((x - cx) ** 2 / 1.1 ** 2 + (y - cy) ** 2 / 1.0 ** 2 + (z - cz) ** 2 / 0.6 ** 2)
    f += 0.45 * np.exp(-((r - 0.95) ** 2) / (2 * 0.06 ** 2))
    v = np.clip(np.rint(255.0 * f / f.max()), 0, 255).astype(np.uint8)
    img = vtk.vtkImageData()
    img.SetDimensions(*dims)
    img.SetSpacing(*spacing)
    img.SetOrigin(*origin)
    arr = numpy_to_vtk(v.ravel(), deep=1, array_type=vtk.VTK_UNSIGNED_CHAR)
    arr.SetName("density")
    img.GetPointData().SetScalars(arr)
    w = vtk.vtkXMLImageDataWriter()
    w.SetFileName(os.path.join(OUT, "u8_blobs.vti"))
    w.SetInputData(img)
    w.SetDataModeToAppended()
    w.EncodeAppendedDataOff()
    w.SetCompressorTypeToZLib()
    if not w.Write():
        raise SystemExit("could not write u8_blobs.vti")
    print("wrote", os.path.join(OUT, "u8_blobs.vti"), "range", v.min(), v.max())


def cells_full():
    cells = (32, 28, 24)
    spacing = 0.05
    origin = (-0.8, -0.7, -0.6)
    i, j, k = (np.arange(n, dtype=np.float64) for n in cells)
    # Cell centres.
    z, y, x = np.meshgrid(origin[2] + spacing * (k + 0.5), origin[1] + spacing * (j + 0.5),
                          origin[0] + spacing * (i + 0.5), indexing="ij")
    f = 0.25 + 0.375 * (1.0 + np.sin(3.1 * x + 1.3) * np.cos(2.3 * y - 0.4) * np.cos(1.7 * z + 0.2))
    v = f.astype(np.float32)
    img = vtk.vtkImageData()
    img.SetDimensions(cells[0] + 1, cells[1] + 1, cells[2] + 1)
    img.SetSpacing(spacing, spacing, spacing)
    img.SetOrigin(*origin)
    arr = numpy_to_vtk(v.ravel(), deep=1, array_type=vtk.VTK_FLOAT)
    arr.SetName("density")
    img.GetCellData().SetScalars(arr)
    w = vtk.vtkXMLImageDataWriter()
    w.SetFileName(os.path.join(OUT, "cells_full.vti"))
    w.SetInputData(img)
    w.SetDataModeToAppended()
    w.EncodeAppendedDataOff()
    w.SetCompressorTypeToZLib()
    if not w.Write():
        raise SystemExit("could not write cells_full.vti")
    print("wrote", os.path.join(OUT, "cells_full.vti"), "range", v.min(), v.max())


if __name__ == "__main__":
    os.makedirs(OUT, exist_ok=True)
    u8_blobs()
    cells_full()
