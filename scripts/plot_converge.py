#!/usr/bin/env python3
"""Plots the CSV that `volbatch converge` (or `volbatch bench --mitsuba`) writes: RMSE against
time, log-log, one line per integrator (`multiple-scattering` for that model's ladder of
paths per pixel; a renderer's name for the bench), VTK's points (integrator `vtk`) as black
crosses, decades labelled on both axes and a legend to the right of the plot
(docs/accuracy.md).

Usage:  "$(scripts/setup)/bin/python" scripts/plot_converge.py CSV PNG

Points with a zero RMSE or time cannot be placed on log axes and are left out, as are the
columns other than integrator, seconds and rmse. The PNG carries no date or version, so the
same CSV gives the same file with the same matplotlib.
"""
import csv
import math
import sys

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402  (after the backend is chosen)
from matplotlib.ticker import LogLocator, NullLocator  # noqa: E402

# Line colours, in legend order; an integrator not listed here comes after them in grey.
COLORS = {
    "riemann": "#d62728",
    "exact": "#1f77b4",
    "preintegrated": "#2ca02c",
    "adaptive": "#ff7f0e",
    "reference": "#9467bd",
    "multiple-scattering": "#8c564b",
    "vtk": "#000000",
    "volbatch": "#1f77b4",
    "mitsuba-scalar_rgb": "#d62728",
    "mitsuba-llvm_ad_rgb": "#ff7f0e",
}
REQUIRED = ("integrator", "seconds", "rmse")


def read_points(path):
    """(integrator, seconds, rmse) of every row with a positive time and RMSE."""
    with open(path, newline="") as f:
        reader = csv.DictReader(f)
        rows = list(reader)
        missing = [c for c in REQUIRED if c not in (reader.fieldnames or ())]
    if missing:
        raise ValueError(f"{path}: no column {', '.join(missing)} (not a `volbatch converge` CSV)")
    points = []
    for n, row in enumerate(rows, start=2):
        try:
            seconds, rmse = float(row["seconds"]), float(row["rmse"])
        except (TypeError, ValueError):
            raise ValueError(f"{path}:{n}: seconds and rmse must be numbers") from None
        if seconds > 0 and rmse > 0 and math.isfinite(seconds) and math.isfinite(rmse):
            points.append((row["integrator"], seconds, rmse))
    return points


def decades(values, default):
    """The whole decades around `values` (at least one), as exponents."""
    if not values:
        return default
    lo = math.floor(math.log10(min(values)))
    hi = math.ceil(math.log10(max(values)))
    return lo, max(hi, lo + 1)


def plot(points, png):
    names = [n for n in COLORS if any(p[0] == n for p in points)]
    names += sorted({p[0] for p in points} - set(COLORS))
    fig, ax = plt.subplots(figsize=(8.2, 5.6), dpi=100)
    for name in names:
        line = sorted((s, r) for n, s, r in points if n == name)
        xs, ys = [s for s, _ in line], [r for _, r in line]
        color = COLORS.get(name, "#7f7f7f")
        if name == "vtk":
            ax.plot(xs, ys, "x", color=color, markersize=9, markeredgewidth=2, label=name)
        else:
            ax.plot(xs, ys, "-s", color=color, linewidth=2, markersize=5, label=name)
    ax.set_xscale("log")
    ax.set_yscale("log")
    x0, x1 = decades([p[1] for p in points], (-3, 0))
    y0, y1 = decades([p[2] for p in points], (-6, 0))
    ax.set_xlim(10.0**x0, 10.0**x1)
    ax.set_ylim(10.0**y0, 10.0**y1)
    for axis in (ax.xaxis, ax.yaxis):
        axis.set_major_locator(LogLocator(base=10, numticks=100))
        axis.set_minor_locator(NullLocator())
    ax.grid(True, which="major", color="#c8c8c8", linewidth=1)
    ax.set_axisbelow(True)
    ax.set_xlabel("time (s)")
    ax.set_ylabel("RMSE")
    if names:
        ax.legend(loc="upper left", bbox_to_anchor=(1.02, 1.0), frameon=False)
    fig.tight_layout()
    fig.savefig(png, metadata={"Software": None})
    plt.close(fig)


def main(argv):
    if len(argv) != 3:
        print("usage: plot_converge.py CSV PNG", file=sys.stderr)
        return 2
    try:
        points = read_points(argv[1])
    except (OSError, ValueError) as e:
        print(f"plot_converge.py: {e}", file=sys.stderr)
        return 1
    try:
        plot(points, argv[2])
    except OSError as e:
        print(f"plot_converge.py: cannot write {argv[2]}: {e}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv))
