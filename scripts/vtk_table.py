#!/usr/bin/env python3
"""Prints the README's table: per reference scene, RMSE, max abs and SSIM of volbatch vs the
committed VTK reference, with render.compat = "vtk" and with compat = "none" (the default).

    cargo build --release && python3 scripts/vtk_table.py [path/to/volbatch]

Needs no VTK (it uses the committed references). Each scene is copied to a temporary file with
its `compat` line set, relative paths made absolute, then `volbatch render` and `volbatch diff`.
"""
import glob
import os
import re
import subprocess
import sys
import tempfile

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
VB = sys.argv[1] if len(sys.argv) > 1 else os.path.join(
    os.environ.get("CARGO_TARGET_DIR", os.path.join(REPO, "target")), "release", "volbatch")


def measure(scene, mode, ref, tmp):
    text = open(scene).read()
    text = re.sub(r'(?m)^compat\s*=.*$', f'compat = "{mode}"', text)
    if not re.search(r'(?m)^compat\s*=', text):
        text = text.replace("[render]\n", f'[render]\ncompat = "{mode}"\n', 1)
    sdir = os.path.dirname(scene)
    text = re.sub(r'(?m)^source\s*=\s*"([^"]+)"',
                  lambda m: f'source = "{os.path.normpath(os.path.join(sdir, m.group(1)))}"', text)
    name = os.path.splitext(os.path.basename(scene))[0]
    path = os.path.join(tmp, f"{name}_{mode}.toml")
    open(path, "w").write(text)
    out = os.path.join(tmp, f"{name}_{mode}.####.exr")
    r = subprocess.run([VB, "render", path, "--frames", "0", "--output", out, "-q"],
                       capture_output=True, text=True)
    if r.returncode != 0:
        return None, r.stderr.strip().splitlines()[-1] if r.stderr.strip() else f"exit {r.returncode}"
    r = subprocess.run([VB, "diff", out.replace("####", "0000"), ref, "--metric", "rmse"],
                       capture_output=True, text=True)
    vals = {}
    for key, pat in [("rmse", r"RMS\s+(\S+)"), ("max", r"max abs\s+(\S+)"), ("ssim", r"SSIM\s+(\S+)")]:
        m = re.search(pat, r.stdout)
        vals[key] = float(m.group(1)) if m else float("nan")
    return vals, None


def main():
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for ref in sorted(glob.glob(os.path.join(REPO, "reference", "*", "frame_0000.exr"))):
            name = os.path.basename(os.path.dirname(ref))
            scene = os.path.join(REPO, "scenes", f"{name}.toml")
            cells = []
            for mode in ("vtk", "none"):
                v, err = measure(scene, mode, ref, tmp)
                cells.append(f"{v['rmse']:.2e} / {v['max']:.2e} / {v['ssim']:.5f}" if v else f"error: {err}")
            rows.append(f"| `{name}` | {cells[0]} | {cells[1]} |")
    print("| scene | compat = \"vtk\": RMSE / max abs / SSIM | default: RMSE / max abs / SSIM |")
    print("| --- | --- | --- |")
    print("\n".join(rows))


if __name__ == "__main__":
    main()
