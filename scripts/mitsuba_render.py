#!/usr/bin/env python3
"""Renders a volbatch scattering scene with Mitsuba 3's `volpath` integrator.

    "$(scripts/setup)/bin/python" scripts/mitsuba_render.py SCENE.toml -o OUT.exr \
        [--spp 1024] [--seeds 16] [--threads 2] [--variant scalar_rgb] [--keep DIR]

What `scripts/vtk_render.py` is to the ray-marching models, this is to
`model = "multiple-scattering"` (and `"single-scattering"`): the same medium, lights and
camera, built as a Mitsuba scene:

- the volume (a .vti/.vtk file or a procedural field, read as vtk_render.py reads it) becomes
  Mitsuba grid volumes (.vol: b'VOL', version 3, float32, x fastest) of the extinction
  sigma_t and of the single-scattering albedo `albedo * colour`. Mitsuba interpolates voxels
  after classifying them and volbatch classifies after interpolating, so the transfer
  function must be linear in the value over the data's range (one segment, or collinear
  nodes): then the two are the same medium, and anything else is refused. Mitsuba puts its
  voxels at cell centres of its grid's box, so that box is the volume's box grown by half a
  spacing on every side, and a `cube` with a `null` BSDF bounds the medium to the volume's
  box, as in volbatch;
- `heterogeneous` medium, `isotropic` or `hg` phase; `directional` lights with
  `irradiance = colour * intensity`, `point` lights with that `intensity`, a headlight as a
  directional light along the view; the environment as a `constant` emitter, which camera
  rays that miss the medium also see, so `[render] background` must equal
  `[scattering] environment`;
- `max_depth = max_bounces + 1` (unlimited: -1), so single scattering is `max_depth = 2`;
- a `perspective` (or `orthographic`) sensor with the vertical field of view, an `hdrfilm`
  with a `box` pixel filter: a pixel is the mean over its area, which is volbatch's
  `[scattering] jitter = true`.

The image is the mean of `--seeds` independent renders of `--spp` paths each; the spread of
the seeds gives each pixel's standard error per channel. Writes a float EXR, row 0 = top (as
volbatch): R, G, B the mean, A = 1, and `se.R`, `se.G`, `se.B` the standard errors of the mean;
the header records the command, the Mitsuba version, the paths per pixel and the render time
of each seed. Exit 2 for a scene it cannot render faithfully, 1 for other errors.
"""
import argparse
import os
import shlex
import struct
import sys
import tempfile
import time
import tomllib

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import vtk_render  # noqa: E402


class SceneError(Exception):
    """The scene uses something this script cannot give Mitsuba faithfully (exit 2)."""


def refuse(cond, what):
    if cond:
        raise SceneError(what)


def linear_nodes(nodes, lo, hi, what):
    """(a, b) with f(v) = a + b v on [lo, hi] for the piecewise-linear nodes [[v, y...], ...]
    (each y may be a vector), or SceneError when f is not one line there."""
    xs = np.array([n[0] for n in nodes], dtype=np.float64)
    ys = np.array([n[1:] for n in nodes], dtype=np.float64)

    def f(v):
        return np.array([np.interp(v, xs, ys[:, k]) for k in range(ys.shape[1])])

    a_lo, a_hi = f(lo), f(hi)
    slope = (a_hi - a_lo) / (hi - lo) if hi > lo else np.zeros_like(a_lo)
    inner = [x for x in xs if lo < x < hi] + list(np.linspace(lo, hi, 7))
    for v in inner:
        line = a_lo + slope * (v - lo)
        refuse(not np.allclose(f(v), line, rtol=1e-6, atol=1e-9 * (1 + abs(line).max())),
               f"{what} is not linear over the data's range [{lo:g}, {hi:g}] (Mitsuba would "
               "interpolate classified voxels, volbatch classifies interpolated values)")
    return a_lo - slope * lo, slope


def write_vol(path, values, lo, size):
    """A Mitsuba 3 grid volume: values[z, y, x, c] float32 on the box lo..lo + size."""
    nz, ny, nx, nc = values.shape
    with open(path, "wb") as f:
        f.write(b"VOL" + bytes([3]))
        f.write(struct.pack("<i", 1))
        f.write(struct.pack("<3i", nx, ny, nz))
        f.write(struct.pack("<i", nc))
        f.write(struct.pack("<6f", *lo, *(lo + size)))
        f.write(np.ascontiguousarray(values, dtype="<f4").tobytes())


def scene_dict(scene, scene_path, tmp):
    """The Mitsuba scene (a dict for mi.load_dict) of frame 0 of a volbatch scene."""
    import mitsuba as mi
    from vtk.util.numpy_support import vtk_to_numpy
    render = scene.get("render", {})
    model = render.get("model", "emission-absorption")
    refuse(model not in ("multiple-scattering", "single-scattering"),
           f"render.model = {model!r}: only the scattering models have a Mitsuba counterpart")
    for key in ("clip_plane", "crop", "scalar_clip", "slice", "isosurface", "track", "shading"):
        refuse(key in scene, f"[{key}] is not translated to Mitsuba")
    cam = scene["camera"]
    for key in ("orbit", "path", "clipping_range", "fit"):
        refuse(key in cam, f"camera.{key} is not translated to Mitsuba")
    s = scene.get("scattering", {})
    refuse(model == "single-scattering" and not s.get("shadows", True),
           "shadows = false (Mitsuba always attenuates)")
    if model == "multiple-scattering":
        refuse(not s.get("jitter", False),
               "[scattering] jitter = false: Mitsuba's pixels are means over their area; set "
               "jitter = true in the scene")
    environment = np.array(s.get("environment", [0.0, 0.0, 0.0]), dtype=np.float64)
    background = np.array(render.get("background", [0.0, 0.0, 0.0]), dtype=np.float64)
    refuse(not np.array_equal(environment, background),
           "[render] background differs from [scattering] environment (in Mitsuba, camera "
           "rays that miss see the environment)")

    img = vtk_render.load_volume(scene, os.path.dirname(scene_path))
    nx, ny, nz = img.GetDimensions()
    values = vtk_to_numpy(img.GetPointData().GetScalars()).astype(np.float64)
    values = values.reshape(nz, ny, nx)
    origin = np.array(img.GetOrigin(), dtype=np.float64)
    spacing = np.array(img.GetSpacing(), dtype=np.float64)
    lo, hi = float(values.min()), float(values.max())

    t = scene["transfer"]
    for key in ("opacity", "levoy", "gradient_opacity", "scale", "shift"):
        refuse(key in t, f"transfer.{key} (give `extinction`, linear over the data's range)")
    a, b = linear_nodes(t["extinction"], lo, hi, "transfer.extinction")
    sigma_t = np.maximum(a[0] + b[0] * values, 0.0)
    c0, c1 = linear_nodes(t["color"], lo, hi, "transfer.color")
    albedo = float(s.get("albedo", 1.0))
    rgb = np.clip(albedo * (c0[None, None, None, :] + c1 * values[..., None]), 0.0, 1.0)

    # Voxel centres of Mitsuba's grid on volbatch's points: its box is one spacing larger.
    grid_lo = origin - 0.5 * spacing
    grid_size = spacing * np.array([nx, ny, nz], dtype=np.float64)
    box_lo = origin
    box_size = spacing * (np.array([nx, ny, nz], dtype=np.float64) - 1.0)
    write_vol(os.path.join(tmp, "sigma_t.vol"), sigma_t[..., None], grid_lo, grid_size)
    write_vol(os.path.join(tmp, "albedo.vol"), rgb, grid_lo, grid_size)
    T = mi.ScalarTransform4f
    grid_to_world = T().translate(grid_lo.tolist()).scale(grid_size.tolist())

    if s.get("phase", "isotropic") == "henyey-greenstein":
        phase = {"type": "hg", "g": float(s.get("g", 0.0))}
    else:
        phase = {"type": "isotropic"}
    medium = {
        "type": "heterogeneous",
        "sigma_t": {"type": "gridvolume", "filename": os.path.join(tmp, "sigma_t.vol"),
                    "to_world": grid_to_world},
        "albedo": {"type": "gridvolume", "filename": os.path.join(tmp, "albedo.vol"),
                   "to_world": grid_to_world},
        "scale": 1.0,
        "phase": phase,
    }
    centre = box_lo + 0.5 * box_size
    cube = {
        "type": "cube",
        "to_world": T().translate(centre.tolist()).scale((0.5 * box_size).tolist()),
        "bsdf": {"type": "null"},
        "interior": medium,
    }

    out = scene["output"]
    width, height = int(out["width"]), int(out["height"])
    position = np.array(cam["position"], dtype=np.float64)
    focal = np.array(cam.get("focal_point", [0.0, 0.0, 0.0]), dtype=np.float64)
    up = np.array(cam.get("up", [0.0, 1.0, 0.0]), dtype=np.float64)
    film = {"type": "hdrfilm", "width": width, "height": height, "pixel_format": "rgb",
            "rfilter": {"type": "box"}}
    look = T().look_at(origin=position.tolist(), target=focal.tolist(), up=up.tolist())
    if cam.get("projection", "perspective") == "orthographic":
        half = float(cam.get("parallel_scale", 1.0))
        sensor = {"type": "orthographic", "film": film,
                  "to_world": look @ T().scale([half * width / height, half, 1.0])}
    else:
        sensor = {"type": "perspective", "fov": float(cam.get("fov", 30.0)), "fov_axis": "y",
                  "film": film, "to_world": look}
    sensor["sampler"] = {"type": "independent", "sample_count": 1}

    forward = (focal - position) / np.linalg.norm(focal - position)
    d = {"type": "scene", "sensor": sensor, "volume": cube}
    for i, light in enumerate(scene.get("light", [])):
        power = (np.array(light.get("color", [1.0, 1.0, 1.0]), dtype=np.float64)
                 * float(light.get("intensity", 1.0)))
        value = {"type": "rgb", "value": power.tolist()}
        kind = light["kind"]
        if kind == "point":
            d[f"light{i}"] = {"type": "point", "position": light["position"], "intensity": value}
        else:
            direction = forward if kind == "headlight" else np.array(light["direction"], float)
            d[f"light{i}"] = {"type": "directional", "direction": direction.tolist(),
                              "irradiance": value}
    if environment.max() > 0.0:
        d["environment"] = {"type": "constant",
                            "radiance": {"type": "rgb", "value": environment.tolist()}}
    max_bounces = s.get("max_bounces")
    if model == "single-scattering":
        max_bounces = 1
    d["integrator"] = {"type": "volpath",
                       "max_depth": -1 if max_bounces is None else int(max_bounces) + 1}
    return d, (width, height)


def render(scene_path, spp, seeds, threads, variant, keep=None):
    """(mean[h, w, 3], standard error[h, w, 3], seconds per seed, Mitsuba version)."""
    import mitsuba as mi
    mi.set_variant(variant)
    if threads:
        import drjit as dr
        dr.set_thread_count(threads)
    with open(scene_path, "rb") as f:
        scene = tomllib.load(f)
    with tempfile.TemporaryDirectory() as tmp:
        d, (w, h) = scene_dict(scene, scene_path, keep or tmp)
        d["sensor"]["sampler"]["sample_count"] = spp
        mts = mi.load_dict(d)
        images, seconds = [], []
        for seed in range(seeds):
            t0 = time.perf_counter()
            img = np.array(mi.render(mts, seed=seed, spp=spp), dtype=np.float64)
            seconds.append(time.perf_counter() - t0)
            images.append(img[:, :, :3])
    stack = np.stack(images)
    mean = stack.mean(axis=0)
    se = stack.std(axis=0, ddof=1) / np.sqrt(seeds) if seeds > 1 else np.zeros_like(mean)
    return mean, se, seconds, mi.__version__


def write_exr(path, mean, se, attrs):
    h, w, _ = mean.shape
    channels = {c: np.ascontiguousarray(mean[:, :, i], dtype=np.float32)
                for i, c in enumerate("RGB")}
    channels["A"] = np.ones((h, w), dtype=np.float32)
    for i, c in enumerate("RGB"):
        channels[f"se.{c}"] = np.ascontiguousarray(se[:, :, i], dtype=np.float32)
    vtk_render.write_channels(path, channels, attrs)


def main(argv):
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("scene")
    p.add_argument("-o", "--output", required=True)
    p.add_argument("--spp", type=int, default=1024, help="paths per pixel of each seed")
    p.add_argument("--seeds", type=int, default=16, help="independent renders averaged")
    p.add_argument("--threads", type=int, default=0, help="Mitsuba's threads (0: all)")
    p.add_argument("--variant", default="scalar_rgb")
    p.add_argument("--keep", help="write the .vol grids here (and keep them)")
    a = p.parse_args(argv)
    if a.spp < 1 or a.seeds < 1:
        p.error("--spp and --seeds must be at least 1")
    if a.keep:
        os.makedirs(a.keep, exist_ok=True)
    try:
        mean, se, seconds, version = render(a.scene, a.spp, a.seeds, a.threads, a.variant,
                                            a.keep)
    except SceneError as e:
        print(f"mitsuba_render.py: {a.scene}: {e}", file=sys.stderr)
        return 2
    except (OSError, KeyError, vtk_render.SceneError, vtk_render.InputError) as e:
        print(f"mitsuba_render.py: {a.scene}: {e}", file=sys.stderr)
        return 1
    command = "scripts/mitsuba_render.py " + " ".join(shlex.quote(x) for x in argv)
    write_exr(a.output, mean, se, {
        "command": command,
        "renderer": f"Mitsuba {version} {a.variant} volpath",
        "spp": str(a.spp),
        "seeds": str(a.seeds),
        "seconds": " ".join(f"{s:.3f}" for s in seconds),
    })
    print(f"{a.output}: {mean.shape[1]}x{mean.shape[0]}, {a.seeds} x {a.spp} spp, "
          f"{sum(seconds):.1f} s, mean {mean.mean():.5f}, "
          f"relative standard error of the mean {se.mean() / max(mean.mean(), 1e-30):.2e}")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
