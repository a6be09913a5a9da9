#!/usr/bin/python3
"""Plots of a morph, like the paper's figures, from the files `morph --plot DIR` writes.

  joints_inputs.png  configuration variables and inputs, desired dashed (Fig. 2)
  cost.png           cost against iteration, and |Dh.zeta| (Fig. 3)
  frames.png         frames of the marionette against the source pose (Fig. 4)
"""
import csv
import json
import os
import sys

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402


def read_table(path):
    with open(path) as f:
        rows = list(csv.reader(f))
    header, body = rows[0], rows[1:]
    cols = {name: [] for name in header}
    for row in body:
        for name, value in zip(header, row):
            cols[name].append(value)
    return header, cols


def numeric(values):
    return [float(v) for v in values]


def plot_joints_inputs(out, result, desired, report):
    header, res = result
    _, des = desired
    t = numeric(res["time"])
    names = [h for h in header[1:] if not h.endswith("_dot") and not h.endswith("_tension")]
    if len(names) > 10:
        # A big marionette: a few joints and inputs, those the source moves most.
        def spread(name):
            values = numeric(des[name]) if name in des else numeric(res[name])
            return max(values) - min(values)
        inputs = [n for n in names if n.endswith("_ddot")]
        kinematic = {n[: -len("_ddot")] for n in inputs}
        joints = [n for n in names if n not in kinematic and n not in inputs]
        names = sorted(joints, key=spread, reverse=True)[:5] + sorted(inputs, key=spread, reverse=True)[:3]
    fig, axes = plt.subplots(len(names), 1, figsize=(8, 1.8 * len(names)), sharex=True)
    for ax, name in zip(axes, names):
        ax.plot(t, numeric(res[name]), label="admissible")
        if name in des:
            ax.plot(t, numeric(des[name]), "--", label="desired")
        ax.set_ylabel(name, fontsize=8)
        ax.grid(alpha=0.3)
    axes[0].legend(loc="upper right", fontsize=8)
    axes[0].set_title("%s: admissible (solid) and desired (dashed)" % report.get("model", ""))
    axes[-1].set_xlabel("time (s)")
    fig.tight_layout()
    fig.savefig(os.path.join(out, "joints_inputs.png"), dpi=90)
    plt.close(fig)


def plot_cost(out, report):
    history = report["history"]
    it = [h["iteration"] for h in history]
    fig, (a, b) = plt.subplots(1, 2, figsize=(9, 3.2))
    a.semilogy(it, [h["cost"] for h in history], "o-")
    a.set_xlabel("iteration")
    a.set_ylabel("cost")
    a.grid(alpha=0.3)
    colors = ["tab:blue" if h["method"] == "steepest" else "tab:red" for h in history]
    b.semilogy(it, [max(abs(h["descent"]), 1e-300) for h in history], "-", color="gray")
    b.scatter(it, [max(abs(h["descent"]), 1e-300) for h in history], c=colors, zorder=3)
    b.set_xlabel("iteration (blue: steepest, red: Newton)")
    b.set_ylabel("|Dh . zeta|")
    b.grid(alpha=0.3)
    fig.suptitle("cost %.6g after %d iterations (%s)" % (report["final_cost"], report["iterations"], report["status"]))
    fig.tight_layout()
    fig.savefig(os.path.join(out, "cost.png"), dpi=90)
    plt.close(fig)


def plot_frames(out, drawing, count=6):
    header, cols = drawing
    segments = [h[: -len("_x0")] for h in header if h.endswith("_x0")]
    times = numeric(cols["time"])
    frames = {}
    for i, (t, which) in enumerate(zip(times, cols["which"])):
        frames[(t, which)] = [[float(cols["%s_%s" % (s, c)][i]) for c in ("x0", "y0", "z0", "x1", "y1", "z1")]
                              for s in segments]
    # Draw in the plane of largest spread (the arm moves in x-y, the puppet in x-z).
    spread = []
    for axis in range(3):
        vals = [seg[axis + e] for segs in frames.values() for seg in segs for e in (0, 3)]
        spread.append(max(vals) - min(vals))
    ax0, ax1 = sorted(sorted(range(3), key=lambda a: -spread[a])[:2])
    # A body moving in 3D (z up: the puppet) is drawn from the front with the source
    # beside it; a planar one (the arm) against the source pose on top of it.
    beside = (ax0, ax1) == (0, 2) and spread[1] > 0.05
    shift = (spread[0] + 0.3) if beside else 0.0
    if beside:
        frames = {key: [s if which == "result" else [s[0] + shift, s[1], s[2], s[3] + shift, s[4], s[5]] for s in segs]
                  for key, segs in frames.items() for which in [key[1]]}
    all_a = [seg[ax0 + e] for segs in frames.values() for seg in segs for e in (0, 3)]
    all_b = [seg[ax1 + e] for segs in frames.values() for seg in segs for e in (0, 3)]
    unique_times = sorted(set(times))
    picks = [unique_times[int((k + 0.5) * (len(unique_times) - 1) / count)] for k in range(count)]
    fig, axes = plt.subplots(2, (count + 1) // 2, figsize=(12, 6))
    for ax, t in zip(axes.flat, picks):
        for which, style, color in (("desired", "--", "tab:gray"), ("result", "-", "tab:blue")):
            for name, seg in zip(segments, frames[(t, which)]):
                is_string = name.startswith("string_")
                ax.plot([seg[ax0], seg[ax0 + 3]], [seg[ax1], seg[ax1 + 3]], style,
                        color="tab:orange" if is_string else color, lw=0.8 if is_string else 2.0,
                        alpha=0.6 if which == "desired" else 1.0)
        ax.set_xlim(min(all_a) - 0.05, max(all_a) + 0.05)
        ax.set_ylim(min(all_b) - 0.05, max(all_b) + 0.05)
        ax.set_aspect("equal")
        ax.set_title("t = %.2f s" % t, fontsize=9)
        ax.grid(alpha=0.3)
    fig.suptitle("marionette (solid) %s the source pose (dashed); strings orange" %
                 ("beside" if beside else "against"), fontsize=10)
    fig.tight_layout()
    fig.savefig(os.path.join(out, "frames.png"), dpi=90)
    plt.close(fig)


def main():
    if len(sys.argv) != 2:
        print("usage: plot_morph.py DIR", file=sys.stderr)
        return 2
    out = sys.argv[1]
    with open(os.path.join(out, "report.json")) as f:
        report = json.load(f)
    result = read_table(os.path.join(out, "result.csv"))
    desired = read_table(os.path.join(out, "desired.csv"))
    plot_joints_inputs(out, result, desired, report)
    plot_cost(out, report)
    plot_frames(out, read_table(os.path.join(out, "drawing.csv")))
    return 0


if __name__ == "__main__":
    sys.exit(main())
