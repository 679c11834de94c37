#!/usr/bin/env python3
"""Renders one frame of a volbatch scene with VTK's vtkFixedPointVolumeRayCastMapper.

    "$(scripts/setup)/bin/python" scripts/vtk_render.py SCENE.toml --frame N -o OUT.exr [--threads T]

Writes a float RGBA EXR (row 0 = top, like volbatch) made from the mapper's internal 15-bit
ray-cast image (not the 8-bit, resampled framebuffer), composited over the scene background as
out = src + (1 - a) * bg, with header attributes naming the VTK version and the command.

Only the part of a scene that VTK can express is accepted; anything else (analytic evaluation,
extinction that has no exact opacity equivalent, blend modes the mapper lacks, tricubic
interpolation, point lights, scattering, ...) is an error with exit code 2, never silently
dropped. Exit codes: 0 ok, 2 the scene cannot be rendered by VTK (or bad arguments),
3 an input file is missing/unreadable, 1 anything else.

The mapping, key by key, is in docs/validation.md; what the mapper does with it is in
docs/vtk-semantics.md.
"""
import argparse
import ctypes
import math
import os
import sys
import time
import tomllib

os.environ.setdefault("VTK_DEFAULT_OPENGL_WINDOW", "vtkOSOpenGLRenderWindow")

import numpy as np  # noqa: E402


class SceneError(Exception):
    """The scene uses something VTK cannot render (exit 2)."""


class InputError(Exception):
    """An input file is missing or unreadable (exit 3)."""


# ----------------------------------------------------------------------------- scene checks

KNOWN = {
    "output": {"path", "width", "height", "frames"},
    "camera": {"projection", "position", "focal_point", "up", "fov", "parallel_scale", "orbit",
               "clipping_range"},
    "volume": {"source", "array", "component", "gaussian", "sphere", "ramp", "box",
               "marschner-lobb", "grid", "evaluate"},
    "transfer": {"color", "opacity", "extinction", "unit_distance", "gradient_opacity", "levoy"},
    "render": {"step", "step_unit", "interpolation", "early_termination", "background",
               "integrator", "model", "blend", "order", "compat"},
    "shading": {"ambient", "diffuse", "specular", "specular_power", "model", "two_sided"},
}
SUB = {
    ("camera", "orbit"): {"axis", "turns"},
    ("volume", "gaussian"): {"center", "sigma", "amplitude"},
    ("volume", "sphere"): {"center", "radius"},
    ("volume", "ramp"): {"gradient", "offset"},
    ("volume", "box"): {"value"},
    ("volume", "marschner-lobb"): {"fm", "alpha"},
    ("volume", "grid"): {"dimensions", "origin", "spacing"},
}
ARRAYS = {
    "light": {"kind", "direction", "position", "color", "intensity"},
    "clip_plane": {"origin", "normal"},
}
TOP = {"output", "camera", "volume", "transfer", "render", "shading", "light", "clip_plane",
       "crop", "scattering"}


def check_keys(scene):
    for k in scene:
        if k not in TOP:
            raise SceneError(f"unknown top-level table [{k}]")
    for table, keys in KNOWN.items():
        for k in scene.get(table, {}):
            if k not in keys:
                raise SceneError(f"unknown key `{k}` in [{table}]")
    for (table, sub), keys in SUB.items():
        for k in scene.get(table, {}).get(sub, {}):
            if k not in keys:
                raise SceneError(f"unknown key `{k}` in [{table}.{sub}]")
    for table, keys in ARRAYS.items():
        for item in scene.get(table, []):
            for k in item:
                if k not in keys:
                    raise SceneError(f"unknown key `{k}` in [[{table}]]")
    for k in scene.get("crop", {}):
        if k not in ("min", "max"):
            raise SceneError(f"unknown key `{k}` in [crop]")


def reject(cond, what):
    if cond:
        raise SceneError(f"VTK's vtkFixedPointVolumeRayCastMapper cannot render this: {what}")


def parse_frames(s):
    """The frame grammar of src/farm.rs (N, A-B, A-BxS, A-B:S, comma separated)."""
    out = []
    for item in s.split(","):
        item = item.strip()
        step = 1
        for sep in "x:":
            if sep in item:
                item, st = item.split(sep, 1)
                step = int(st)
        body = item[1:] if item.startswith("-") else item
        if "-" in body:
            at = body.index("-") + (1 if item.startswith("-") else 0)
            a, b = int(item[:at]), int(item[at + 1:])
        else:
            a = b = int(item)
        d = 1 if b >= a else -1
        for n in range(abs(b - a) // step + 1):
            f = a + d * n * step
            if f not in out:
                out.append(f)
    return out


# ----------------------------------------------------------------------------- volumes

def procedural_values(vol):
    """The procedural field of src/volume/procedural.rs sampled on the [volume.grid] as float32,
    with the same f64 arithmetic; returns (values[k,j,i], dims, origin, spacing)."""
    kinds = [k for k in ("gaussian", "sphere", "ramp", "box", "marschner-lobb") if k in vol]
    if len(kinds) != 1:
        raise SceneError("[volume] needs exactly one of source or a procedural table")
    kind = kinds[0]
    p = vol[kind]
    g = vol.get("grid", {})
    dims = [int(n) for n in g.get("dimensions", [64, 64, 64])]
    extent = np.array([n - 1 for n in dims], dtype=np.float64)
    spacing = np.array(g["spacing"], dtype=np.float64) if "spacing" in g else 2.0 / extent
    origin = np.array(g["origin"], dtype=np.float64) if "origin" in g else (-0.5 * spacing) * extent
    i = np.arange(dims[0], dtype=np.float64)
    j = np.arange(dims[1], dtype=np.float64)
    k = np.arange(dims[2], dtype=np.float64)
    z, y, x = np.meshgrid(spacing[2] * k + origin[2], spacing[1] * j + origin[1],
                          spacing[0] * i + origin[0], indexing="ij")
    if kind == "gaussian":
        c = p.get("center", [0.0, 0.0, 0.0])
        sigma = float(p.get("sigma", 0.25))
        amp = float(p.get("amplitude", 1.0))
        r2 = (x - c[0]) ** 2 + (y - c[1]) ** 2 + (z - c[2]) ** 2
        v = amp * np.exp(-r2 / (2.0 * sigma * sigma))
    elif kind == "sphere":
        c = p.get("center", [0.0, 0.0, 0.0])
        v = float(p.get("radius", 0.8)) - np.sqrt((x - c[0]) ** 2 + (y - c[1]) ** 2 + (z - c[2]) ** 2)
    elif kind == "ramp":
        gr = p.get("gradient", [0.5, 0.0, 0.0])
        v = float(p.get("offset", 0.0)) + (gr[0] * x + gr[1] * y + gr[2] * z)
    elif kind == "box":
        v = np.full(x.shape, float(p.get("value", 1.0)))
    else:
        fm = float(p.get("fm", 6.0))
        alpha = float(p.get("alpha", 0.25))
        r = np.sqrt(x * x + y * y)
        rho = np.cos(2.0 * math.pi * fm * np.cos(math.pi * r / 2.0))
        v = (1.0 - np.sin(math.pi * z / 2.0) + alpha * (1.0 + rho)) / (2.0 * (1.0 + alpha))
    return v.astype(np.float32), dims, origin, spacing


def image_from_numpy(values, dims, origin, spacing):
    import vtk
    from vtk.util.numpy_support import numpy_to_vtk
    img = vtk.vtkImageData()
    img.SetDimensions(*dims)
    img.SetOrigin(*[float(o) for o in origin])
    img.SetSpacing(*[float(s) for s in spacing])
    arr = numpy_to_vtk(np.ascontiguousarray(values).ravel(), deep=1)
    arr.SetName("values")
    img.GetPointData().SetScalars(arr)
    return img


def load_volume(scene, scene_dir):
    """vtkImageData with the active point scalars set to the single component to render."""
    import vtk
    from vtk.util.numpy_support import vtk_to_numpy
    vol = scene["volume"]
    reject(vol.get("evaluate", "grid") != "grid",
           "`evaluate = \"analytic\"` (VTK samples a grid; use evaluate = \"grid\")")
    if "source" not in vol:
        reject("array" in vol or "component" in vol, "array/component on a procedural field")
        values, dims, origin, spacing = procedural_values(vol)
        return image_from_numpy(values, dims, origin, spacing)
    path = os.path.normpath(os.path.join(scene_dir, vol["source"]))
    if not os.path.isfile(path):
        raise InputError(f"{path}: no such volume file")
    if path.endswith(".vti"):
        reader = vtk.vtkXMLImageDataReader()
    elif path.endswith(".vtk"):
        reader = vtk.vtkStructuredPointsReader()
        reader.ReadAllScalarsOn()
        reader.ReadAllVectorsOn()
        reader.ReadAllFieldsOn()
    else:
        raise SceneError(f"{path}: only .vtk and .vti volumes can be rendered with VTK")
    reader.SetFileName(path)
    reader.Update()
    img = reader.GetOutput()
    if img is None or img.GetNumberOfPoints() == 0:
        raise InputError(f"{path}: VTK could not read it")
    d = img.GetDirectionMatrix() if hasattr(img, "GetDirectionMatrix") else None
    if d is not None and not all(d.GetElement(r, c) == (1.0 if r == c else 0.0)
                                 for r in range(3) for c in range(3)):
        raise SceneError(f"{path}: a non-identity direction matrix (the fixed-point mapper ignores it)")
    pd = img.GetPointData()
    name = vol.get("array")
    kind = None
    if name is not None and name.startswith(("point:", "cell:")):
        kind, name = name.split(":", 1)
    arr = None
    if kind != "cell":
        arr = pd.GetArray(name) if name is not None else pd.GetScalars()
        if arr is None and name is None and pd.GetNumberOfArrays() > 0:
            arr = pd.GetArray(0)
    if arr is None and kind != "point":
        cd = img.GetCellData()
        arr = cd.GetArray(name) if name is not None else cd.GetScalars() or (
            cd.GetArray(0) if cd.GetNumberOfArrays() > 0 else None)
        if arr is not None:
            return cell_centres(img, arr, vol.get("component"), path)
    if arr is None:
        raise InputError(f"{path}: no point array {vol.get('array', '(active scalars)')!r}")
    comp = vol.get("component")
    n = arr.GetNumberOfComponents()
    if n > 1 or comp is not None:
        a = vtk_to_numpy(arr).reshape(arr.GetNumberOfTuples(), n)
        if comp == "magnitude":
            one = np.sqrt((a.astype(np.float64) ** 2).sum(axis=1)).astype(np.float32)
        elif isinstance(comp, int) and 0 <= comp < n:
            one = np.ascontiguousarray(a[:, comp])
        elif comp is None:
            raise SceneError(f"{path}: array {arr.GetName()!r} has {n} components; set [volume] component")
        else:
            raise SceneError(f"component {comp!r} is not an index < {n} or \"magnitude\"")
        dims = img.GetDimensions()
        out = image_from_numpy(one.reshape(dims[2], dims[1], dims[0]), dims,
                               img.GetOrigin(), img.GetSpacing())
        return out
    if arr is not pd.GetScalars():
        pd.SetActiveScalars(arr.GetName())
    return img


def cell_centres(img, arr, comp, path):
    """A cell array as volbatch reads it (docs/vtk.md): point data on the grid of cell centres
    (one point per cell, origin shifted by half a spacing on every axis with cells)."""
    from vtk.util.numpy_support import vtk_to_numpy
    n = arr.GetNumberOfComponents()
    reject(n > 1 or comp is not None, f"{path}: a multi-component cell array")
    dims = img.GetDimensions()
    cells = [max(d - 1, 1) for d in dims]
    spacing = img.GetSpacing()
    origin = [o + (0.5 * s if d > 1 else 0.0) for o, s, d in zip(img.GetOrigin(), spacing, dims)]
    values = vtk_to_numpy(arr).reshape(cells[2], cells[1], cells[0])
    return image_from_numpy(values, cells, origin, spacing)


# ----------------------------------------------------------------------------- render

def orbit(cam, scene, frame):
    o = cam.get("orbit")
    pos = np.array(cam["position"], dtype=np.float64)
    up = np.array(cam.get("up", [0.0, 1.0, 0.0]), dtype=np.float64)
    fp = np.array(cam.get("focal_point", [0.0, 0.0, 0.0]), dtype=np.float64)
    if not o:
        return pos, fp, up
    frames = parse_frames(scene.get("output", {}).get("frames", "0"))
    first, last = min(frames), max(frames)
    axis = np.array(o.get("axis", up), dtype=np.float64)
    axis /= np.linalg.norm(axis)
    angle = 2.0 * math.pi * float(o.get("turns", 1.0)) * (frame - first) / (last - first + 1)

    def rot(v):  # Rodrigues: the same rotation as glam's DQuat::from_axis_angle
        c, s = math.cos(angle), math.sin(angle)
        return v * c + np.cross(axis, v) * s + axis * np.dot(axis, v) * (1.0 - c)

    return fp + rot(pos - fp), fp, rot(up)


def transfer_functions(t, step_world):
    """(vtkColorTransferFunction, vtkPiecewiseFunction, unit_distance)."""
    import vtk
    reject("levoy" in t, "[[transfer.levoy]] classification")
    reject("gradient_opacity" in t,
           "gradient_opacity (VTK's is an 8-bit table over a quarter of the data range, not comparable)")
    # Repeated node values are vertical steps: without AllowDuplicateScalars VTK replaces
    # the earlier node of the pair, turning the step into a ramp.
    ctf = vtk.vtkColorTransferFunction()
    ctf.AllowDuplicateScalarsOn()
    for v, r, g, b in t["color"]:
        ctf.AddRGBPoint(float(v), float(r), float(g), float(b))
    otf = vtk.vtkPiecewiseFunction()
    otf.AllowDuplicateScalarsOn()
    unit = float(t.get("unit_distance", 1.0))
    if ("opacity" in t) == ("extinction" in t):
        raise SceneError("[transfer] needs exactly one of opacity or extinction")
    if "opacity" in t:
        for v, a in t["opacity"]:
            otf.AddPoint(float(v), float(a))
    else:
        nodes = t["extinction"]
        # a = 1 - exp(-sigma * d0) is the same model only where sigma is constant between the
        # nodes: VTK interpolates a linearly, volbatch interpolates sigma linearly.
        for (v0, s0), (v1, s1) in zip(nodes, nodes[1:]):
            if s0 != s1:
                raise SceneError(
                    f"extinction {s0} -> {s1} between values {v0} and {v1}: VTK interpolates opacity, "
                    "not extinction, so only piecewise-constant extinction converts exactly")
        for v, s in nodes:
            otf.AddPoint(float(v), float(-math.expm1(-float(s) * unit)))
    return ctf, otf, unit


def build(scene, scene_path, frame, threads):
    import vtk
    check_keys(scene)
    scene_dir = os.path.dirname(os.path.abspath(scene_path))
    out = scene.get("output", {})
    cam = scene["camera"]
    r = scene.get("render", {})
    reject("scattering" in scene or r.get("model", "emission-absorption") != "emission-absorption",
           f"render.model = {r.get('model')!r} (only emission-absorption)")
    reject(r.get("order", "front-to-back") != "front-to-back", "render.order = back-to-front")
    blend = r.get("blend", "composite")
    reject(blend not in ("composite", "maximum", "minimum", "additive"),
           f"blend = {blend!r} (the fixed-point mapper has composite, maximum, minimum, additive)")
    interp = r.get("interpolation", "trilinear")
    reject(interp not in ("trilinear", "nearest"), f"interpolation = {interp!r}")
    notes = []
    if "early_termination" in r:
        notes.append("render.early_termination is not used: VTK stops at transmittance < 255/32767")

    image = load_volume(scene, scene_dir)
    spacing = image.GetSpacing()
    step = float(r.get("step", 0.5))
    unit = r.get("step_unit", "voxel")
    step_world = step * min(spacing) if unit == "voxel" else step

    mapper = vtk.vtkFixedPointVolumeRayCastMapper()
    mapper.SetInputData(image)
    mapper.AutoAdjustSampleDistancesOff()
    mapper.LockSampleDistanceToInputSpacingOff()
    mapper.SetImageSampleDistance(1.0)
    mapper.SetSampleDistance(step_world)
    mapper.IntermixIntersectingGeometryOff()
    if threads:
        mapper.SetNumberOfThreads(int(threads))
    {"composite": mapper.SetBlendModeToComposite, "maximum": mapper.SetBlendModeToMaximumIntensity,
     "minimum": mapper.SetBlendModeToMinimumIntensity,
     "additive": mapper.SetBlendModeToAdditive}[blend]()

    planes = vtk.vtkPlaneCollection()
    for p in scene.get("clip_plane", []):
        pl = vtk.vtkPlane()
        pl.SetOrigin(*p["origin"])
        pl.SetNormal(*p["normal"])
        planes.AddItem(pl)
    if planes.GetNumberOfItems():
        mapper.SetClippingPlanes(planes)
    if "crop" in scene:
        lo, hi = scene["crop"]["min"], scene["crop"]["max"]
        mapper.CroppingOn()
        mapper.SetCroppingRegionPlanes(lo[0], hi[0], lo[1], hi[1], lo[2], hi[2])
        mapper.SetCroppingRegionFlagsToSubVolume()

    ctf, otf, unit_distance = transfer_functions(scene["transfer"], step_world)
    prop = vtk.vtkVolumeProperty()
    prop.SetColor(ctf)
    prop.SetScalarOpacity(otf)
    prop.SetScalarOpacityUnitDistance(unit_distance)
    prop.SetInterpolationType(vtk.VTK_LINEAR_INTERPOLATION if interp == "trilinear"
                              else vtk.VTK_NEAREST_INTERPOLATION)
    prop.IndependentComponentsOn()

    ren = vtk.vtkRenderer()
    bg = [float(c) for c in r.get("background", [0.0, 0.0, 0.0])]
    ren.SetBackground(*bg)
    sh = scene.get("shading")
    if sh is not None:
        reject(sh.get("model", "blinn-phong") != "blinn-phong", "shading.model = phong (VTK is Blinn-Phong)")
        prop.ShadeOn()
        prop.SetAmbient(float(sh.get("ambient", 0.1)))
        prop.SetDiffuse(float(sh.get("diffuse", 0.7)))
        prop.SetSpecular(float(sh.get("specular", 0.2)))
        prop.SetSpecularPower(float(sh.get("specular_power", 10.0)))
        ren.SetTwoSidedLighting(1 if sh.get("two_sided", True) else 0)
        reject(blend in ("maximum", "minimum"), "shading with maximum/minimum blending")
    else:
        prop.ShadeOff()
    for li in scene.get("light", []):
        kind = li.get("kind")
        L = vtk.vtkLight()
        L.SetColor(*[float(c) for c in li.get("color", [1.0, 1.0, 1.0])])
        L.SetIntensity(float(li.get("intensity", 1.0)))
        L.PositionalOff()
        if kind == "headlight":
            L.SetLightTypeToHeadlight()
        elif kind == "directional":
            d = np.array(li["direction"], dtype=np.float64)
            L.SetLightTypeToSceneLight()
            L.SetFocalPoint(0.0, 0.0, 0.0)
            L.SetPosition(*(-d / np.linalg.norm(d)))
        else:
            raise SceneError(f"light kind {kind!r}: the mapper uses every light as a directional one")
        ren.AddLight(L)

    volume = vtk.vtkVolume()
    volume.SetMapper(mapper)
    volume.SetProperty(prop)
    ren.AddVolume(volume)

    w, h = int(out.get("width", 640)), int(out.get("height", 480))
    win = vtk.vtkRenderWindow()
    win.SetOffScreenRendering(1)
    win.SetMultiSamples(0)
    win.SetSize(w, h)
    win.AddRenderer(ren)

    pos, fp, up = orbit(cam, scene, frame)
    c = ren.GetActiveCamera()
    c.SetPosition(*pos)
    c.SetFocalPoint(*fp)
    c.SetViewUp(*up)
    if cam.get("projection", "perspective") == "orthographic":
        c.ParallelProjectionOn()
        c.SetParallelScale(float(cam.get("parallel_scale", 1.0)))
    else:
        c.ParallelProjectionOff()
        c.SetViewAngle(float(cam.get("fov", 30.0)))
    if "clipping_range" in cam:
        near, far = cam["clipping_range"]
        c.SetClippingRange(float(near), float(far))
    else:
        ren.ResetCameraClippingRange()
        notes.append("no camera.clipping_range: VTK chose %g..%g (samples are anchored at the near plane)"
                     % c.GetClippingRange())
    return win, ren, mapper, (w, h), bg, notes, step_world, c.GetClippingRange()


def read_raycast_image(mapper, size):
    """The mapper's premultiplied 15-bit RGBA as float32 [h, w, 4], row 0 = bottom."""
    rc = mapper.GetRayCastImage()
    mem = list(rc.GetImageMemorySize())
    use = list(rc.GetImageInUseSize())
    org = list(rc.GetImageOrigin())
    w, h = size
    full = np.zeros((h, w, 4), dtype=np.float32)
    if use[0] <= 0 or use[1] <= 0:
        return full, (mem, use, org)
    addr = rc.GetImage()
    if isinstance(addr, str):  # VTK's wrapped pointer: '_<hex>_p_void' (or 'Addr=0x..')
        text = addr.lstrip("_").split("_")[0]
        ptr = int(text.replace("Addr=", ""), 16)
    else:
        ptr = int(addr)
    buf = (ctypes.c_uint16 * (mem[0] * mem[1] * 4)).from_address(ptr)
    img = np.frombuffer(buf, dtype=np.uint16).reshape(mem[1], mem[0], 4).astype(np.float32) / 32767.0
    x0, y0 = org
    uw, uh = min(use[0], w - x0), min(use[1], h - y0)
    full[y0:y0 + uh, x0:x0 + uw] = img[:uh, :uw]
    return full, (mem, use, org)


def write_exr(path, rgba_top_down, attrs):
    channels = {c: np.ascontiguousarray(rgba_top_down[:, :, i]) for i, c in enumerate("RGBA")}
    write_channels(path, channels, attrs)


def write_channels(path, channels, attrs):
    """A float EXR of the named channels (2D arrays, row 0 = top) with the header attributes
    `attrs`, written to a temporary name and renamed."""
    import OpenEXR
    header = {"compression": OpenEXR.ZIP_COMPRESSION, "type": OpenEXR.scanlineimage}
    header.update(attrs)
    os.makedirs(os.path.dirname(os.path.abspath(path)), exist_ok=True)
    tmp = f"{path}.tmp-{os.getpid()}.exr"
    try:
        with OpenEXR.File(header, channels) as f:
            f.write(tmp)
        os.replace(tmp, path)
    finally:
        if os.path.exists(tmp):
            os.remove(tmp)


def main(argv):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("scene")
    ap.add_argument("--frame", type=int, default=None, help="frame number (default: the scene's first)")
    ap.add_argument("-o", "--output", required=True, help="the EXR to write")
    ap.add_argument("--threads", type=int, default=None, help="VTK ray-cast threads (default: VTK's)")
    args = ap.parse_args(argv)
    import vtk
    try:
        with open(args.scene, "rb") as f:
            scene = tomllib.load(f)
    except FileNotFoundError:
        raise InputError(f"{args.scene}: cannot read the scene file")
    except tomllib.TOMLDecodeError as e:
        raise SceneError(f"{args.scene}: {e}")
    frame = args.frame
    if frame is None:
        frame = parse_frames(scene.get("output", {}).get("frames", "0"))[0]
    win, ren, mapper, size, bg, notes, step_world, crange = build(scene, args.scene, frame, args.threads)
    t0 = time.perf_counter()
    win.Render()
    seconds = time.perf_counter() - t0
    src, (mem, use, org) = read_raycast_image(mapper, size)
    a = src[:, :, 3:4]
    out = src.copy()
    out[:, :, :3] = src[:, :, :3] + (1.0 - a) * np.array(bg, dtype=np.float32)
    out = out[::-1]  # VTK rows are bottom-up, EXR rows top-down
    for n in notes:
        print(f"vtk_render: note: {n}", file=sys.stderr)
    attrs = {
        "software": f"VTK {vtk.vtkVersion.GetVTKVersion()} vtkFixedPointVolumeRayCastMapper",
        "vtk/version": vtk.vtkVersion.GetVTKVersion(),
        "vtk/command": " ".join(["scripts/vtk_render.py"] + argv),
        "vtk/threads": str(mapper.GetNumberOfThreads()),
        "vtk/sampleDistance": float(step_world),
        "vtk/clippingRange": "%r %r" % tuple(crange),
        "vtk/renderSeconds": float(seconds),
        "vtk/rayCastImage": f"memory {mem[0]}x{mem[1]} in-use {use[0]}x{use[1]} origin {org[0]},{org[1]}",
        "volbatch/frame": float(frame),
    }
    if notes:
        attrs["vtk/notes"] = "; ".join(notes)
    write_exr(args.output, out, attrs)
    print(f"vtk_render: {args.output}: {size[0]}x{size[1]}, {seconds:.3f} s render, "
          f"{mapper.GetNumberOfThreads()} threads", file=sys.stderr)
    win.Finalize()
    return 0


if __name__ == "__main__":
    try:
        sys.exit(main(sys.argv[1:]))
    except SceneError as e:
        print(f"vtk_render: error: {e}", file=sys.stderr)
        sys.exit(2)
    except InputError as e:
        print(f"vtk_render: error: {e}", file=sys.stderr)
        sys.exit(3)
