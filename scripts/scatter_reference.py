#!/usr/bin/env python3
"""Single scattering integrated exactly, independently of volbatch's integrators.

    "$(scripts/setup)/bin/python" scripts/scatter_reference.py SCENE.toml -o OUT.exr [--nodes 8]

For the scenes of the accuracy suite with `model = "single-scattering"` (scenes/accuracy_scatter.toml):
a procedural field sampled on its [volume.grid] (as volbatch samples it, in float32) and
interpolated trilinearly, a transfer function whose colour and extinction are linear in the
value over the data's range, an orthographic camera, directional lights, isotropic or
Henyey-Greenstein scattering, shadows on. Anything else is refused (exit 2).

Why it is exact: inside one grid cell the trilinear value along a straight line is a cubic in
the distance, so the extinction (linear in the value) is a cubic too, and two-point
Gauss-Legendre integrates it exactly. Every ray, primary and shadow, is cut where it crosses a
cell face; the optical depth of each piece is that two-point rule, so the transmittance toward
the eye and toward the light is exact (to rounding) at any point. The in-scattered radiance
sigma(s) T_eye(s) albedo c(s) E p T_light(s), smooth inside a piece, is integrated by
Gauss-Legendre with --nodes points per piece; the script also integrates with half as many
and prints the largest difference, which bounds its own error.

Writes a float RGBA EXR, row 0 = top (as volbatch), with the command in the header.
tests/suite/scattering.rs compares the integrators against the committed output
(tests/fixtures/accuracy/scatter_exact.exr).
"""
import argparse
import math
import os
import sys
import tomllib

import numpy as np


class SceneError(Exception):
    pass


def refuse(cond, what):
    if cond:
        raise SceneError(what)


def field_values(vol):
    """The procedural field on its grid as float32 [k, j, i] (src/volume/procedural.rs), its
    origin and spacing."""
    refuse("source" in vol or vol.get("evaluate", "grid") != "grid",
           "a procedural field evaluated on its grid")
    g = vol.get("grid", {})
    dims = [int(n) for n in g.get("dimensions", [64, 64, 64])]
    extent = np.array([n - 1 for n in dims], dtype=np.float64)
    spacing = np.array(g["spacing"], dtype=np.float64) if "spacing" in g else 2.0 / extent
    origin = np.array(g["origin"], dtype=np.float64) if "origin" in g else (-0.5 * spacing) * extent
    k, j, i = (np.arange(n, dtype=np.float64) for n in dims[::-1])
    z, y, x = np.meshgrid(spacing[2] * k + origin[2], spacing[1] * j + origin[1],
                          spacing[0] * i + origin[0], indexing="ij")
    if "gaussian" in vol:
        p = vol["gaussian"]
        c = p.get("center", [0.0, 0.0, 0.0])
        s = float(p.get("sigma", 0.25))
        r2 = (x - c[0]) ** 2 + (y - c[1]) ** 2 + (z - c[2]) ** 2
        v = float(p.get("amplitude", 1.0)) * np.exp(-r2 / (2.0 * s * s))
    elif "box" in vol:
        v = np.full(x.shape, float(vol["box"].get("value", 1.0)))
    else:
        raise SceneError("fields: gaussian or box")
    return v.astype(np.float32).astype(np.float64), dims, origin, spacing


def linear_on(nodes, lo, hi, what):
    """(value, a, b) of a piecewise-linear function with no node strictly inside [lo, hi]:
    f(v) = a + b v there (values outside the nodes hold the end nodes)."""
    xs = [float(n[0]) for n in nodes]
    refuse(any(lo < x < hi for x in xs), f"{what}: a node inside the data range [{lo}, {hi}]")
    ys = np.array([n[1:] for n in nodes], dtype=np.float64)
    if lo >= xs[-1]:
        return ys[-1], np.zeros_like(ys[-1])
    if hi <= xs[0]:
        return ys[0], np.zeros_like(ys[0])
    m = max(i for i in range(len(xs) - 1) if xs[i] <= lo)
    slope = (ys[m + 1] - ys[m]) / (xs[m + 1] - xs[m])
    return ys[m] - slope * xs[m], slope


class Grid:
    def __init__(self, values, dims, origin, spacing):
        self.v = values.ravel()
        self.dims = np.array(dims)
        self.origin = origin
        self.spacing = spacing
        self.hi = self.dims - 1.0

    def trilinear(self, p):
        """Trilinear values at index positions p [..., 3]."""
        p = np.clip(p, 0.0, self.hi)
        c = np.minimum(np.floor(p), self.dims - 2).astype(np.int64)
        f = p - c
        nx, ny = self.dims[0], self.dims[1]
        base = c[..., 0] + nx * (c[..., 1] + ny * c[..., 2])
        out = 0.0
        for n in range(8):
            dx, dy, dz = n & 1, (n >> 1) & 1, n >> 2
            w = ((f[..., 0] if dx else 1 - f[..., 0]) * (f[..., 1] if dy else 1 - f[..., 1])
                 * (f[..., 2] if dz else 1 - f[..., 2]))
            out = out + w * self.v[base + dx + nx * (dy + ny * dz)]
        return out


def box_interval(o, d, hi):
    """[t0, t1] (t0 >= 0) of o + t d inside [0, hi] per row (NaN when missed), as clip_to_box."""
    t0 = np.zeros(o.shape[0])
    t1 = np.full(o.shape[0], np.inf)
    miss = np.zeros(o.shape[0], dtype=bool)
    for a in range(3):
        da = d[..., a] if d.ndim > 1 else np.full(o.shape[0], d[a])
        with np.errstate(divide="ignore", invalid="ignore"):
            near = (0.0 - o[:, a]) / da
            far = (hi[a] - o[:, a]) / da
        lo_, hi_ = np.minimum(near, far), np.maximum(near, far)
        par = da == 0.0
        miss |= par & ((o[:, a] < 0.0) | (o[:, a] > hi[a]))
        t0 = np.where(par, t0, np.maximum(t0, lo_))
        t1 = np.where(par, t1, np.minimum(t1, hi_))
    miss |= ~(t0 < t1) | ~np.isfinite(t1)
    return np.where(miss, np.nan, t0), np.where(miss, np.nan, t1)


def cuts(o, d, t0, t1, hi):
    """Sorted distances [n, m] where each ray o + t d crosses an integer plane in [t0, t1],
    t0 and t1 included, padded with t1."""
    n = o.shape[0]
    cols = [t0[:, None], t1[:, None]]
    for a in range(3):
        if d[a] == 0.0:
            continue
        count = int(hi[a]) + 1
        planes = np.arange(count, dtype=np.float64)[None, :]
        t = (planes - o[:, a:a + 1]) / d[a]
        cols.append(t)
    t = np.concatenate(cols, axis=1)
    t = np.where((t > t0[:, None]) & (t < t1[:, None]), t, t1[:, None])
    t[:, 0] = t0
    t.sort(axis=1)
    return t


GL2 = (np.array([-1.0, 1.0]) / math.sqrt(3.0), np.array([1.0, 1.0]))


def depth_of_pieces(grid, o, d, a, b, sig):
    """Optical depth of each piece [a, b] of the rays o + t d (index space, t in world units):
    two-point Gauss-Legendre, exact for the cubic extinction of a piece inside one cell."""
    x, w = GL2
    half = 0.5 * (b - a)
    mid = 0.5 * (a + b)
    tau = 0.0
    for xj, wj in zip(x, w):
        t = mid + half * xj
        v = grid.trilinear(o + t[..., None] * d)
        tau = tau + wj * half * sig(v)
    return tau


def shadow_transmittance(grid, points, d, sig, chunk=4096):
    """exp(-optical depth) from index points [n, 3] along the index-space direction d (per
    world unit) to where the ray leaves the box."""
    out = np.empty(points.shape[0])
    for s in range(0, points.shape[0], chunk):
        p = points[s:s + chunk]
        t0, t1 = box_interval(p, d, grid.hi)
        inside = np.isfinite(t0)
        t0 = np.zeros(p.shape[0])
        t1 = np.where(inside, t1, 0.0)
        t = cuts(p, d, t0, t1, grid.hi)
        a, b = t[:, :-1], t[:, 1:]
        tau = depth_of_pieces(grid, p[:, None, :], d, a, b, sig)
        out[s:s + chunk] = np.exp(-tau.sum(axis=1))
    return out


def render(scene, nodes):
    out = scene["output"]
    cam = scene["camera"]
    r = scene.get("render", {})
    refuse(r.get("model") != "single-scattering", "render.model = \"single-scattering\"")
    refuse(cam.get("projection") != "orthographic", "an orthographic camera")
    refuse("clipping_range" in cam or "clip_plane" in scene or "crop" in scene,
           "no clipping")
    refuse(r.get("interpolation", "trilinear") != "trilinear", "trilinear interpolation")
    refuse(r.get("blend", "composite") != "composite", "composite blending")
    sc = scene.get("scattering", {})
    refuse(not sc.get("shadows", True), "shadows on")
    values, dims, origin, spacing = field_values(scene["volume"])
    grid = Grid(values, dims, origin, spacing)
    lo, hi = float(values.min()), float(values.max())
    tr = scene["transfer"]
    refuse("extinction" not in tr or "opacity" in tr, "transfer.extinction")
    s0, s1 = linear_on(tr["extinction"], lo, hi, "extinction")
    c0, c1 = linear_on(tr["color"], lo, hi, "color")
    sig = lambda v: s0[0] + s1[0] * v  # noqa: E731
    albedo = float(sc.get("albedo", 1.0))
    g = float(sc.get("g", 0.0)) if sc.get("phase", "isotropic") == "henyey-greenstein" else 0.0
    lights = []
    for li in scene.get("light", []):
        refuse(li.get("kind") != "directional", "directional lights")
        ld = np.array(li["direction"], dtype=np.float64)
        ld /= np.linalg.norm(ld)
        e = np.array(li.get("color", [1.0, 1.0, 1.0]), dtype=np.float64) * float(li.get("intensity", 1.0))
        lights.append((ld, e))
    refuse(not lights, "at least one [[light]]")
    bg = np.array(r.get("background", [0.0, 0.0, 0.0]), dtype=np.float64)

    w, h = int(out["width"]), int(out["height"])
    pos = np.array(cam["position"], dtype=np.float64)
    fp = np.array(cam.get("focal_point", [0.0, 0.0, 0.0]), dtype=np.float64)
    upv = np.array(cam.get("up", [0.0, 1.0, 0.0]), dtype=np.float64)
    fwd = (fp - pos) / np.linalg.norm(fp - pos)
    right = np.cross(fwd, upv)
    right /= np.linalg.norm(right)
    up = np.cross(right, fwd)
    scale = float(cam.get("parallel_scale", 1.0))
    xs, ys = np.meshgrid(np.arange(w), np.arange(h))
    sx = 2.0 * (xs.ravel() + 0.5) / w - 1.0
    sy = 1.0 - 2.0 * (ys.ravel() + 0.5) / h
    origins = pos + (right * scale * w / h) * sx[:, None] + (up * scale) * sy[:, None]
    o = (origins - origin) / spacing
    d = fwd / spacing
    to_eye = -fwd
    t0, t1 = box_interval(o, d, grid.hi)
    hit = np.isfinite(t0)

    def image(n_nodes):
        x, wq = np.polynomial.legendre.leggauss(n_nodes)
        rgba = np.zeros((w * h, 4))
        rgba[:, :3] = bg
        idx = np.nonzero(hit)[0]
        oi = o[idx]
        t = cuts(oi, d, t0[idx], t1[idx], grid.hi)
        a, b = t[:, :-1], t[:, 1:]
        tau_piece = depth_of_pieces(grid, oi[:, None, :], d, a, b, sig)
        tau_front = np.cumsum(tau_piece, axis=1) - tau_piece
        # The non-empty pieces, flattened: their ray, ends and optical depth in front.
        ray, k = np.nonzero(b > a)
        a, b, front, op = a[ray, k], b[ray, k], tau_front[ray, k], oi[ray]
        half, mid = 0.5 * (b - a), 0.5 * (a + b)
        radiance = np.zeros((idx.size, 3))
        for xj, wj in zip(x, wq):
            tn = mid + half * xj
            pn = op + tn[:, None] * d
            v = grid.trilinear(pn)
            # Exact optical depth from the piece's start to the node.
            tau_in = depth_of_pieces(grid, op, d, a, tn, sig)
            t_eye = np.exp(-(front + tau_in))
            src = np.zeros((v.size, 3))
            for ld, e in lights:
                tl = shadow_transmittance(grid, pn, -ld / spacing, sig)
                cos = float(np.dot(ld, to_eye))
                p = (1.0 - g * g) / (4.0 * math.pi * (1.0 + g * g - 2.0 * g * cos) ** 1.5)
                src += (tl * p)[:, None] * e
            color = c0 + c1 * v[:, None]
            integrand = (wj * half * sig(v) * t_eye)[:, None] * albedo * color * src
            np.add.at(radiance, ray, integrand)
        t_total = np.exp(-tau_piece.sum(axis=1))
        rgba[idx, :3] = radiance + t_total[:, None] * bg
        rgba[idx, 3] = 1.0 - t_total
        return rgba.reshape(h, w, 4)

    fine = image(nodes)
    coarse = image(max(1, nodes // 2))
    return fine, float(np.abs(fine - coarse).max())


def write_exr(path, rgba, attrs):
    import OpenEXR
    channels = {c: np.ascontiguousarray(rgba[:, :, i].astype(np.float32)) for i, c in enumerate("RGBA")}
    header = {"compression": OpenEXR.ZIP_COMPRESSION, "type": OpenEXR.scanlineimage}
    header.update(attrs)
    os.makedirs(os.path.dirname(os.path.abspath(path)), exist_ok=True)
    with OpenEXR.File(header, channels) as f:
        f.write(path)


def main(argv):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("scene")
    ap.add_argument("-o", "--output", required=True)
    ap.add_argument("--nodes", type=int, default=8, help="Gauss-Legendre nodes per piece")
    args = ap.parse_args(argv)
    with open(args.scene, "rb") as f:
        scene = tomllib.load(f)
    rgba, own = render(scene, args.nodes)
    write_exr(args.output, rgba, {
        "software": "scripts/scatter_reference.py",
        "reference/command": " ".join(["scripts/scatter_reference.py"] + argv),
        "reference/selfError": own,
    })
    print(f"scatter_reference: {args.output}: {rgba.shape[1]}x{rgba.shape[0]}, largest change "
          f"from {max(1, args.nodes // 2)} to {args.nodes} nodes per piece: {own:.3e}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    try:
        sys.exit(main(sys.argv[1:]))
    except SceneError as e:
        print(f"scatter_reference: error: the scene needs {e}", file=sys.stderr)
        sys.exit(2)
