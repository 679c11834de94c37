#!/usr/bin/env python3
"""VTK reference frames: `update [SCENE ...]` (re)renders reference/<scene>/frame_NNNN.exr for
every scenes/ref_*.toml (or only the named ones, e.g. `ref_cells_nearest`, leaving the others'
files untouched); `check` re-renders them into a temporary directory and requires them to be
identical to the committed ones. Called by scripts/update_refs and scripts/check_refs.

Every reference is rendered with 1 VTK thread: VTK's shaded renders of integer data depend on
the thread count (docs/vtk-semantics.md, section 8), and 1 thread is the reproducible choice.

`check` tolerance: exact equality of the R, G, B, A values (max |diff| = 0). The images come
from VTK's fixed-point (integer) ray caster run single-threaded by the pinned vtk wheel, so the
same inputs give the same 15-bit values on any machine; a difference means VTK, the pinned
versions, the scene, the fixture or scripts/vtk_render.py changed, and the references must be
regenerated on purpose (scripts/update_refs) and reviewed. VOLBATCH_REF_TOL=<float> loosens it
(for investigating, not for CI).

Only this script writes under reference/ (tolerance.toml files are hand-written and kept; a
default one is created only when missing).
"""
import datetime
import glob
import os
import subprocess
import sys
import tempfile
import tomllib

import numpy as np

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, os.path.join(REPO, "scripts"))
import vtk_render  # noqa: E402

DEFAULT_TOLERANCE = """\
# Thresholds tests/suite/vtk_reference.rs applies to volbatch's render of this scene against
# VTK's (all given must hold). Start strict; explain every loosening here.
mask_border = 0
max_abs = 0.02      # per-pixel largest channel difference ...
max_percent = 0.5   # ... allowed in at most this % of pixels
rmse = 0.002
ssim = 0.995
"""


def scenes():
    return sorted(glob.glob(os.path.join(REPO, "scenes", "ref_*.toml")))


def frames_of(scene_path):
    with open(scene_path, "rb") as f:
        s = tomllib.load(f)
    return vtk_render.parse_frames(s.get("output", {}).get("frames", "0"))


def render(scene_path, frame, out):
    cmd = [sys.executable, os.path.join(REPO, "scripts", "vtk_render.py"),
           os.path.relpath(scene_path, REPO), "--frame", str(frame), "-o", out, "--threads", "1"]
    r = subprocess.run(cmd, cwd=REPO, capture_output=True, text=True)
    if r.returncode != 0:
        raise SystemExit(f"{' '.join(cmd)} failed ({r.returncode}):\n{r.stderr}")
    return r.stderr


def read_rgba(path):
    import OpenEXR
    with OpenEXR.File(path) as f:
        ch = f.channels()
        if "RGBA" in ch:
            return np.asarray(ch["RGBA"].pixels, dtype=np.float32)
        return np.stack([np.asarray(ch[c].pixels, dtype=np.float32) for c in "RGBA"], axis=-1)


def update(only):
    subprocess.run([sys.executable, os.path.join(REPO, "scripts", "make_ref_fixtures.py")], check=True)
    import vtk
    known = {os.path.splitext(os.path.basename(sp))[0] for sp in scenes()}
    for name in only:
        if name not in known:
            raise SystemExit(f"update_refs: no scenes/{name}.toml")
    for sp in scenes():
        name = os.path.splitext(os.path.basename(sp))[0]
        if only and name not in only:
            continue
        d = os.path.join(REPO, "reference", name)
        os.makedirs(d, exist_ok=True)
        for old in glob.glob(os.path.join(d, "frame_*.exr")):
            os.remove(old)
        lines = []
        for fr in frames_of(sp):
            out = os.path.join("reference", name, f"frame_{fr:04d}.exr")
            log = render(sp, fr, out)
            lines.append(f"- `frame_{fr:04d}.exr`: `scripts/vtk_render.py {os.path.relpath(sp, REPO)} "
                         f"--frame {fr} -o reference/{name}/frame_{fr:04d}.exr --threads 1` "
                         f"({log.strip().splitlines()[-1].split(': ', 2)[-1]})")
        readme = (
            f"# reference/{name}\n\n"
            f"VTK reference frames of `scenes/{name}.toml`, rendered by VTK "
            f"{vtk.vtkVersion.GetVTKVersion()} (`vtkFixedPointVolumeRayCastMapper`, the internal "
            f"15-bit ray-cast image, composited over the background in float) with 1 ray-cast thread.\n\n"
            f"Made by `scripts/update_refs` on {datetime.date.today().isoformat()}; "
            f"`scripts/check_refs` re-renders and requires identical values.\n\n"
            f"Command per frame (threads: 1):\n\n" + "\n".join(lines) + "\n\n"
            "`tolerance.toml` holds the thresholds `cargo test` (tests/suite/vtk_reference.rs) "
            "applies to volbatch's render of the scene.\n")
        with open(os.path.join(d, "README.md"), "w") as f:
            f.write(readme)
        tol = os.path.join(d, "tolerance.toml")
        if not os.path.exists(tol):
            with open(tol, "w") as f:
                f.write(DEFAULT_TOLERANCE)
        print(f"update_refs: {name}: {len(lines)} frame(s)")


def check():
    tol = float(os.environ.get("VOLBATCH_REF_TOL", "0"))
    bad = []
    n = 0
    with tempfile.TemporaryDirectory() as tmp:
        refs = sorted(glob.glob(os.path.join(REPO, "reference", "*", "frame_*.exr")))
        if not refs:
            raise SystemExit("check_refs: no reference frames")
        for ref in refs:
            name = os.path.basename(os.path.dirname(ref))
            fr = int(os.path.basename(ref)[len("frame_"):-len(".exr")])
            sp = os.path.join(REPO, "scenes", f"{name}.toml")
            if not os.path.exists(sp):
                bad.append(f"{name}: scenes/{name}.toml is missing")
                continue
            out = os.path.join(tmp, f"{name}_{fr:04d}.exr")
            render(sp, fr, out)
            a, b = read_rgba(ref), read_rgba(out)
            n += 1
            if a.shape != b.shape:
                bad.append(f"{name} frame {fr}: size {a.shape} vs {b.shape}")
                continue
            d = np.abs(a.astype(np.float64) - b.astype(np.float64))
            if d.max() > tol:
                bad.append(f"{name} frame {fr}: max |diff| {d.max():.3g} in {(d.max(axis=-1) > tol).sum()} pixels")
    for b in bad:
        print(f"check_refs: MISMATCH {b}", file=sys.stderr)
    print(f"check_refs: {n} frame(s) re-rendered, {len(bad)} mismatch(es) (tolerance {tol})")
    return 1 if bad else 0


if __name__ == "__main__":
    if sys.argv[1:2] == ["update"]:
        update(sys.argv[2:])
    elif sys.argv[1:] == ["check"]:
        sys.exit(check())
    else:
        raise SystemExit("usage: refs.py update [SCENE ...] | check")
