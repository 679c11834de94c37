#!/usr/bin/env python3
"""Writes the heterogeneous medium of the Mitsuba 3 comparison scenes (scenes/mitsuba/).

    "$(scripts/setup)/bin/python" scripts/make_mitsuba_fixtures.py

tests/fixtures/mitsuba/cloud.vti: a 40^3 float32 point field in [0, 1] on the box
[-0.5, 0.5]^3 (spacing 1/39), zlib-compressed: five Gaussian puffs of different sizes, cut by
a smooth sinusoidal modulation so that the medium has thin and dense parts, and zero on the
box faces (so that the half voxel by which Mitsuba's grid extends past the box holds nothing).
The scenes give it an extinction linear in the value, so classifying after interpolation
(volbatch) and interpolating classified voxels (Mitsuba) are the same medium.
"""
import os
import sys

import numpy as np

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
OUT = os.path.join(REPO, "tests", "fixtures", "mitsuba", "cloud.vti")
N = 40


def field():
    t = np.linspace(-0.5, 0.5, N)
    z, y, x = np.meshgrid(t, t, t, indexing="ij")
    puffs = [  # centre, radius, weight
        ((0.0, 0.0, 0.0), 0.22, 1.0),
        ((0.17, -0.08, 0.1), 0.13, 0.8),
        ((-0.18, 0.1, -0.05), 0.15, 0.7),
        ((0.05, 0.2, -0.15), 0.1, 0.9),
        ((-0.05, -0.2, 0.2), 0.09, 0.6),
    ]
    v = np.zeros_like(x)
    for (cx, cy, cz), r, w in puffs:
        v += w * np.exp(-((x - cx) ** 2 + (y - cy) ** 2 + (z - cz) ** 2) / (2 * r * r))
    v *= 0.75 + 0.25 * np.sin(11.0 * x + 3.0 * y) * np.cos(9.0 * z - 2.0 * x)
    edge = np.clip((0.5 - np.maximum(np.maximum(abs(x), abs(y)), abs(z))) / 0.08, 0.0, 1.0)
    v *= edge * edge * (3.0 - 2.0 * edge)
    return (v / v.max()).astype(np.float32)


def main():
    import vtk
    from vtk.util.numpy_support import numpy_to_vtk
    v = field()
    img = vtk.vtkImageData()
    img.SetDimensions(N, N, N)
    img.SetOrigin(-0.5, -0.5, -0.5)
    img.SetSpacing(1.0 / (N - 1), 1.0 / (N - 1), 1.0 / (N - 1))
    arr = numpy_to_vtk(np.ascontiguousarray(v).ravel(), deep=1)
    arr.SetName("density")
    img.GetPointData().SetScalars(arr)
    os.makedirs(os.path.dirname(OUT), exist_ok=True)
    w = vtk.vtkXMLImageDataWriter()
    w.SetFileName(OUT)
    w.SetInputData(img)
    w.SetCompressorTypeToZLib()
    w.SetDataModeToAppended()
    w.EncodeAppendedDataOff()
    if not w.Write():
        sys.exit(f"{OUT}: VTK could not write it")
    print(f"{OUT}: {N}^3, max {v.max():.3f}, mean {v.mean():.4f}, "
          f"{os.path.getsize(OUT)} bytes")


if __name__ == "__main__":
    main()
