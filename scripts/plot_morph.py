#!/usr/bin/python3
"""Plots of a morph, like the paper's figures, from the files `morph --plot DIR` writes.

  plot_morph.py DIR                  the figures, into DIR:
    joints_inputs.png  configuration variables and inputs, desired dashed (Fig. 2)
    cost.png           cost against iteration, and |Dh.zeta| (Fig. 3)
    frames.png         frames of the marionette against the source pose (Fig. 4)
  plot_morph.py --animate FILE DIR   an animation (FILE.gif, or FILE.mp4 with ffmpeg) of
                     the marionette beside the source pose (the marionette at the desired
                     configuration), its strings coloured by tension; from DIR's
                     result.csv and drawing.csv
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


def plot_frames(out, drawing, title, count=6):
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
        ax.set_xlabel("%s (m)" % "xyz"[ax0], fontsize=8)
        ax.set_ylabel("%s (m)" % "xyz"[ax1], fontsize=8)
        ax.tick_params(labelsize=7)
        ax.grid(alpha=0.3)
    view = {(0, 1): "side view, the x-y plane", (0, 2): "front view, the x-z plane",
            (1, 2): "side view, the y-z plane"}[(ax0, ax1)]
    fig.suptitle("%s: marionette (solid) %s the source pose (dashed), strings orange; %s" %
                 (title, "beside" if beside else "against", view), fontsize=10)
    fig.tight_layout()
    fig.savefig(os.path.join(out, "frames.png"), dpi=90)
    plt.close(fig)


def animate(path, out, title, fps=20):
    """The marionette (solid; strings coloured by tension, red where one pushes) beside
    the source pose (dashed), over time. A planar marionette in its plane (the arm: a
    side view); one that moves in 3D with z up (the puppet) from the front (x-z) and the
    side (y-z). One frame per 1/fps s of the morph."""
    import matplotlib.animation as animation
    from matplotlib.collections import LineCollection
    from matplotlib.colors import TwoSlopeNorm
    from matplotlib.cm import ScalarMappable

    header, cols = read_table(os.path.join(out, "drawing.csv"))
    _, res = read_table(os.path.join(out, "result.csv"))
    names = [h[: -len("_x0")] for h in header if h.endswith("_x0")]
    strings = [n for n in names if n.startswith("string_")]
    tension = {n: numeric(res["%s_tension" % n[len("string_"):]]) for n in strings}
    times = numeric(cols["time"])
    poses = {"result": [], "desired": []}
    for i, which in enumerate(cols["which"]):
        poses[which].append([[float(cols["%s_%s" % (n, c)][i]) for c in ("x0", "y0", "z0", "x1", "y1", "z1")]
                             for n in names])
    sample_times = times[::2]
    def span(which, axis):
        vals = [seg[axis + e] for pose in poses[which] for seg in pose for e in (0, 3)]
        return min(vals), max(vals)
    spread = [(min(span("result", k)[0], span("desired", k)[0]), max(span("result", k)[1], span("desired", k)[1]))
              for k in range(3)]
    extent = [hi - lo for lo, hi in spread]

    def beside(axis):
        """The shift along `axis` that puts the source pose 0.3 m past the marionette."""
        return span("result", axis)[1] - span("desired", axis)[0] + 0.3
    # A marionette that moves in 3D: front and side views, the source pose beside it; a
    # planar one: its plane, the source pose over it (as the paper's figures draw it).
    if min(extent) > 0.05:
        views = [("front", 0, 2, beside(0)), ("side", 1, 2, beside(1))]
    else:
        a, b = sorted(sorted(range(3), key=lambda k: -extent[k])[:2])
        views = [("side", a, b, 0.0)]
    all_tensions = [v for values in tension.values() for v in values] or [0.0, 1.0]
    low, high = min(min(all_tensions), -1e-3), max(max(all_tensions), 1e-3)
    norm, cmap = TwoSlopeNorm(vmin=low, vcenter=0.0, vmax=high), plt.get_cmap("RdYlGn")
    height = 4.0 if len(views) == 2 else 3.2
    def limits(axis, shift):
        (r0, r1), (d0, d1) = span("result", axis), span("desired", axis)
        return min(r0, d0 + shift) - 0.05, max(r1, d1 + shift) + 0.05
    widths = [min(max(height * (limits(a, shift)[1] - limits(a, shift)[0]) / (extent[b] + 0.1), 2.0), 7.0)
              for _, a, b, shift in views]
    fig, axes = plt.subplots(1, len(views), figsize=(sum(widths) + 1.4, height + 0.8), squeeze=False,
                             gridspec_kw={"width_ratios": widths})
    artists = []
    for ax, (view, a, b, shift) in zip(axes[0], views):
        ax.set_xlim(*limits(a, shift))
        ax.set_ylim(spread[b][0] - 0.05, spread[b][1] + 0.05)
        ax.set_aspect("equal")
        ax.set_xlabel("%s (m)" % "xyz"[a], fontsize=8)
        ax.set_ylabel("%s (m)" % "xyz"[b], fontsize=8)
        ax.tick_params(labelsize=7)
        ax.grid(alpha=0.3)
        ax.set_title("%s: marionette %s source (dashed)" % (view, "|" if shift else "over"), fontsize=8)
        source = LineCollection([], linewidths=1.5, colors="tab:gray", linestyles="dashed")
        bodies = LineCollection([], linewidths=2.5, colors="tab:blue")
        cords = LineCollection([], linewidths=1.2)
        for collection in (source, bodies, cords):
            ax.add_collection(collection)
        artists.append((a, b, shift, bodies, cords, source))
    fig.colorbar(ScalarMappable(norm=norm, cmap=cmap), ax=axes[0].tolist(), shrink=0.7, fraction=0.04, pad=0.03,
                 label="string tension (N); red: pushing")
    clock = fig.suptitle("", fontsize=10)
    step = max(1, int(round(1.0 / fps / max(sample_times[1] - sample_times[0], 1e-9)))) if len(sample_times) > 1 else 1
    picks = list(range(0, len(sample_times), step))

    def draw(k):
        for a, b, shift, bodies, cords, source in artists:
            result, desired = poses["result"][k], poses["desired"][k]
            bodies.set_segments([[(s[a], s[b]), (s[a + 3], s[b + 3])] for n, s in zip(names, result)
                                 if not n.startswith("string_")])
            cords.set_segments([[(s[a], s[b]), (s[a + 3], s[b + 3])] for n, s in zip(names, result)
                                if n.startswith("string_")])
            cords.set_color([cmap(norm(tension[n][k])) for n in strings])
            source.set_segments([[(s[a] + shift, s[b]), (s[a + 3] + shift, s[b + 3])] for n, s in zip(names, desired)])
        clock.set_text("%s   t = %.2f s" % (title, sample_times[k]))
        return []

    movie = animation.FuncAnimation(fig, draw, frames=picks, blit=False)
    if path.endswith(".mp4"):
        if not animation.FFMpegWriter.isAvailable():
            raise SystemExit("%s: writing .mp4 needs ffmpeg (apt-get install ffmpeg); .gif needs nothing more" % path)
        writer = animation.FFMpegWriter(fps=fps)
    elif path.endswith(".gif"):
        writer = animation.PillowWriter(fps=fps)
    else:
        raise SystemExit("%s: an animation is .gif or .mp4" % path)
    movie.save(path, writer=writer, dpi=72)
    plt.close(fig)


def main():
    args = sys.argv[1:]
    if len(args) == 3 and args[0] == "--animate":
        out = args[2]
        with open(os.path.join(out, "report.json")) as f:
            report = json.load(f)
        animate(args[1], out, report.get("model") or "morph")
        return 0
    if len(args) != 1:
        print("usage: plot_morph.py DIR | plot_morph.py --animate FILE.gif|FILE.mp4 DIR", file=sys.stderr)
        return 2
    out = args[0]
    with open(os.path.join(out, "report.json")) as f:
        report = json.load(f)
    result = read_table(os.path.join(out, "result.csv"))
    desired = read_table(os.path.join(out, "desired.csv"))
    plot_joints_inputs(out, result, desired, report)
    plot_cost(out, report)
    plot_frames(out, read_table(os.path.join(out, "drawing.csv")), report.get("model") or "morph")
    return 0


if __name__ == "__main__":
    sys.exit(main())
