#!/usr/bin/env python3
"""Times VTK's vtkFixedPointVolumeRayCastMapper Render() on volbatch scenes (for `volbatch bench --vtk`).

    "$(scripts/setup)/bin/python" scripts/bench_vtk.py --runs 5 SCENE.toml:THREADS [SCENE.toml:THREADS ...]

Each scene is built exactly as scripts/vtk_render.py builds it (same volume, transfer function,
camera, image size, sample distance; see docs/validation.md), with the mapper's thread count set
by SetNumberOfThreads (and vtkMultiThreader's global maximum). The first Render() is excluded
(it builds the mapper's tables, gradients and window); then RUNS renders are timed and one JSON
line per scene is printed on stdout: {"scene", "threads", "seconds": [...], "median", "peak_rss_mib"}.
peak_rss_mib is the process's peak so far (ru_maxrss: it never decreases, so only the first
scene's, or the largest, is meaningful). A scene VTK cannot render prints {"scene", "error"}.
"""
import argparse
import json
import os
import resource
import statistics
import sys
import time
import tomllib

os.environ.setdefault("VTK_DEFAULT_OPENGL_WINDOW", "vtkOSOpenGLRenderWindow")
sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))

import vtk_render  # noqa: E402


def time_scene(path, threads, runs):
    import vtk
    with open(path, "rb") as f:
        scene = tomllib.load(f)
    frame = vtk_render.parse_frames(scene.get("output", {}).get("frames", "0"))[0]
    vtk.vtkMultiThreader.SetGlobalMaximumNumberOfThreads(int(threads))
    win, ren, mapper, size, bg, notes, step_world, crange = vtk_render.build(scene, path, frame, threads)
    win.Render()  # excluded: first render
    seconds = []
    for _ in range(runs):
        # Touch the camera so nothing could be reused from the previous frame.
        ren.GetActiveCamera().Modified()
        t0 = time.perf_counter()
        win.Render()
        seconds.append(time.perf_counter() - t0)
    used = mapper.GetNumberOfThreads()
    win.Finalize()
    return {
        "scene": path,
        "threads": int(threads),
        "mapper_threads": int(used),
        "size": list(size),
        "sample_distance": step_world,
        "seconds": seconds,
        "median": statistics.median(seconds),
        "peak_rss_mib": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0,
    }


def main(argv):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--runs", type=int, default=5)
    ap.add_argument("scenes", nargs="+", help="SCENE.toml:THREADS")
    args = ap.parse_args(argv)
    import vtk
    print(json.dumps({"vtk_version": vtk.vtkVersion.GetVTKVersion()}), flush=True)
    for item in args.scenes:
        path, _, threads = item.rpartition(":")
        try:
            out = time_scene(path, int(threads), args.runs)
        except vtk_render.SceneError as e:
            out = {"scene": path, "threads": int(threads), "error": str(e)}
        print(json.dumps(out), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
