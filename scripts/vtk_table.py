#!/usr/bin/env python3
"""Prints the README's table: per reference scene, RMSE, max abs and SSIM of volbatch vs the
committed VTK reference, with render.compat = "vtk" and with compat = "none" (the default).

    cargo build --release && python3 scripts/vtk_table.py [path/to/volbatch] [--pixels]

With --pixels it prints docs/vtk-compat.md's table instead, which adds the compat-mode maximum
in 15-bit units (1/32767), the pixels whose largest channel differs at all, and the
default-mode pixels differing by more than 0.1.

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
ARGS = [a for a in sys.argv[1:] if not a.startswith("--")]
PIXELS = "--pixels" in sys.argv[1:]
VB = ARGS[0] if ARGS else os.path.join(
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
    vals = {}
    # Pixels with any difference, and with a channel differing by more than 0.1.
    for key, fail in [("any", "1e-9"), ("over", "0.1")]:
        r = subprocess.run([VB, "diff", out.replace("####", "0000"), ref, "--fail", fail],
                           capture_output=True, text=True)
        m = re.search(r"pixels compared\s+(\d+)", r.stdout)
        vals["pixels"] = int(m.group(1)) if m else 0
        m = re.search(r"over \S+\s+(\S+)% of pixels", r.stdout)
        vals[key] = round(float(m.group(1)) * vals["pixels"] / 100) if m else -1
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
            (c, cerr), (d, derr) = (measure(scene, mode, ref, tmp) for mode in ("vtk", "none"))
            if c is None or d is None:
                rows.append(f"| `{name}` | error: {cerr or derr} |")
            elif PIXELS:
                rows.append(
                    f"| `{name}` | {c['rmse']:.2e} | {c['max']:.2e} ({round(c['max'] * 32767)}/32767) "
                    f"| {c['any']} / {c['pixels']} | {d['rmse']:.2e} | {d['max']:.2e} | {d['ssim']:.5f} "
                    f"| {d['over']} |")
            else:
                rows.append(f"| `{name}` | {c['rmse']:.2e} / {c['max']:.2e} / {c['ssim']:.5f} "
                            f"| {d['rmse']:.2e} / {d['max']:.2e} / {d['ssim']:.5f} |")
    if PIXELS:
        print("| scene | compat RMSE | compat max abs | pixels differing | default RMSE "
              "| default max abs | default SSIM | default: pixels off by > 0.1 |")
        print("| --- | --- | --- | --- | --- | --- | --- | --- |")
    else:
        print("| scene | compat = \"vtk\": RMSE / max abs / SSIM | default: RMSE / max abs / SSIM |")
        print("| --- | --- | --- |")
    print("\n".join(rows))


if __name__ == "__main__":
    main()
