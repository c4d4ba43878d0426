"""Figures 9, 10 and 11 of the paper (section 4) drawn from a ``handscan analyze`` folder.

    a = handscan.open_analysis(DIR)
    figure9(a, "fig9.png")     # per point (index order, segments T1 ... W): mean deformation (mm),
                               #   its variance (mm²), the poses with a value (point_stats.csv)
    figure10(a, "fig10.png")   # pose_KKKK_colour.ply in world mm, 0 mm blue -> >= 4.3 mm red,
                               #   grey without a value; two orthographic views
    panels = figure11_panels(a)  # per joint: PCA of its pose parameters, the chosen point
    figure11(a, "fig11.png", panels)

matplotlib (python3-matplotlib) is imported on the first drawing, with the Agg backend;
figure11_panels needs numpy only.
"""

import numpy as np

from .analysis import AnalysisError, pca, pose_features, representative_point

RED_MM = 4.3          # the colour scale's top, as in the paper's Fig. 10
GREY = (0.5, 0.5, 0.5, 1.0)  # no value: (128, 128, 128) as in pose_KKKK_colour.ply


def pyplot():
    try:
        import matplotlib
    except ImportError:
        raise AnalysisError("matplotlib missing (Debian: apt-get install python3-matplotlib; "
                            "run /usr/bin/python3)") from None
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    return plt


def segment_runs(names):
    """[(name, first, end)] of consecutive equal names (points.csv's segment column)."""
    names = np.asarray(names)
    if len(names) == 0:
        return []
    cut = np.flatnonzero(names[1:] != names[:-1]) + 1
    starts = np.concatenate([[0], cut])
    ends = np.concatenate([cut, [len(names)]])
    return [(str(names[s]), int(s), int(e)) for s, e in zip(starts, ends)]


def _segment_axes(ax, runs, label=True):
    for i, (_, s, e) in enumerate(runs):
        if i % 2:
            ax.axvspan(s - 0.5, e - 0.5, color="0.92", zorder=0, lw=0)
        if i:
            ax.axvline(s - 0.5, color="0.55", lw=0.7, zorder=1)
    ax.set_xticks([(s + e - 1) / 2 for _, s, e in runs])
    ax.set_xticklabels([n for n, _, _ in runs] if label else [])
    ax.tick_params(axis="x", length=0)
    ax.grid(axis="y", color="0.85", lw=0.5)


def figure9(a, path):
    plt = pyplot()
    st = a.point_stats
    P, N = len(st), a.pose_count
    x = np.arange(P)
    runs = segment_runs(a.points["segment"])
    ms = float(np.clip(4.5 - 0.8 * np.log10(max(P, 1)), 0.7, 3.0))  # dots that stay apart
    fig, axes = plt.subplots(3, 1, figsize=(14, 9), sharex=True, constrained_layout=True)
    panels = [
        ("mean_mm", "(a) mean non-rigid deformation", "mean (mm)", "tab:blue"),
        ("var_mm2", "(b) variance of the deformation", "variance (mm²)", "tab:purple"),
        ("count", "(c) poses with a value", "poses", "tab:green"),
    ]
    for ax, (col, title, ylabel, colour) in zip(axes, panels):
        y = st[col].astype(np.float64)
        _segment_axes(ax, runs, label=ax is axes[-1])
        ax.plot(x, y, ls="none", marker="o", ms=ms, mew=0, color=colour, zorder=2)
        if col == "count":
            ax.axhline(N, color="0.3", ls="--", lw=0.8, zorder=3)
            ax.annotate("all %d poses" % N, (0.995, N), xycoords=("axes fraction", "data"),
                        va="bottom", ha="right", fontsize=8, color="0.3")
            ax.set_ylim(0, max(N, 1) * 1.08)
        else:
            top = np.nanmax(y) if np.isfinite(y).any() else 1.0
            ax.set_ylim(0, max(top, 1e-6) * 1.06)
        ax.set_title(title, loc="left", fontsize=11)
        ax.set_ylabel(ylabel)
    axes[-1].set_xlim(-0.5, P - 0.5)
    axes[-1].set_xlabel("points of the segments' shapes, in index order (%d points; vertical "
                        "lines: segment boundaries)" % P)
    fig.suptitle("Fig. 9 — non-rigid deformation per shape point over %d poses [%d, %d)"
                 % (N, a.first_pose, a.end_pose), fontsize=13)
    fig.savefig(path, dpi=110)
    plt.close(fig)


def _view_axes(xyz):
    """The world axis the cloud is thinnest along (a hand's thickness) and the two others,
    in right-handed order, so that a view along +axis shows them as (right, up)."""
    finite = np.all(np.isfinite(xyz), axis=1)
    ext = np.ptp(xyz[finite], axis=0) if finite.any() else np.ones(3)
    w = int(np.argmin(ext))
    return w, (w + 1) % 3, (w + 2) % 3


def _marker_area(u, v, pt_per_mm):
    """Scatter marker area (pt²) so that the points of one side roughly tile the shape."""
    n = len(u)
    if n == 0:
        return 4.0
    span = max(float(np.ptp(u)), float(np.ptp(v)), 1e-6)
    cells = 150
    cu = np.clip(((u - u.min()) / span * cells).astype(int), 0, cells - 1)
    cv = np.clip(((v - v.min()) / span * cells).astype(int), 0, cells - 1)
    occupied = len(np.unique(cu * cells + cv)) * (span / cells) ** 2
    per_point = occupied / max(n / 2.0, 1.0)  # about half the points face the other view
    diameter_pt = 1.5 * np.sqrt(per_point) * pt_per_mm
    return float(np.clip(diameter_pt ** 2, 0.3, 80.0))


def figure10(a, path):
    plt = pyplot()
    from matplotlib import cm, colors
    from matplotlib.lines import Line2D
    shape = a.colour_shape()
    vx = shape.vertex
    xyz = shape.xyz
    names = vx.dtype.names
    cmap = plt.get_cmap("jet")
    norm = colors.Normalize(0.0, RED_MM, clip=True)
    if "deformation_mm" in names:
        d = vx["deformation_mm"].astype(np.float64)
        rgba = cmap(norm(np.nan_to_num(d, nan=0.0)))
        rgba[~np.isfinite(d)] = GREY
    elif all(c in names for c in ("red", "green", "blue")):
        d = None
        rgba = np.ones((len(vx), 4))
        rgba[:, :3] = np.stack([vx["red"], vx["green"], vx["blue"]], axis=1) / 255.0
    else:
        raise AnalysisError("%s: vertex properties: expected deformation_mm or red green blue "
                            "(got '%s')" % (a.file(a.colour_ply_name()), " ".join(names)))
    keep = np.all(np.isfinite(xyz), axis=1)
    xyz, rgba = xyz[keep], rgba[keep]
    if len(xyz) == 0:
        xyz, rgba = np.zeros((0, 3)), np.zeros((0, 4))
    w, ui, vi = _view_axes(xyz)
    axis = "xyz"
    lo = xyz.min(axis=0) if len(xyz) else np.zeros(3)
    hi = xyz.max(axis=0) if len(xyz) else np.ones(3)
    pad = 0.03 * max(float(np.max(hi - lo)), 1.0)
    lo, hi = lo - pad, hi + pad
    su, sv = float(hi[ui] - lo[ui]), float(hi[vi] - lo[vi])
    # Two views side by side when the shape is tall, one above the other when it is wide.
    stacked = su > 1.3 * sv
    if stacked:
        pw = 12.5
        ph = float(np.clip(pw * sv / su, 2.5, 6.5))
        fig = plt.figure(figsize=(pw + 1.6, 2 * ph + 1.6), constrained_layout=True)
        gs = fig.add_gridspec(2, 2, width_ratios=[1, 0.03])
        slots, cax = [gs[0, 0], gs[1, 0]], fig.add_subplot(gs[:, 1])
    else:
        ph = 7.0
        pw = float(np.clip(ph * su / sv, 3.5, 7.5))
        fig = plt.figure(figsize=(2 * pw + 1.8, ph + 1.4), constrained_layout=True)
        gs = fig.add_gridspec(1, 3, width_ratios=[1, 1, 0.05])
        slots, cax = [gs[0, 0], gs[0, 1]], fig.add_subplot(gs[0, 2])
    views = [(+1, "above"), (-1, "below")] if w == 2 else [(+1, ""), (-1, "")]
    for slot, (sign, where) in zip(slots, views):
        ax = fig.add_subplot(slot)
        order = np.argsort(sign * xyz[:, w], kind="stable")  # far first: the near ones on top
        u, v = xyz[order, ui], xyz[order, vi]
        ax.set_xlim(lo[ui], hi[ui])
        ax.set_ylim(lo[vi], hi[vi])
        ax.set_aspect("equal", adjustable="box")  # the limits stay: every point in view
        if sign < 0:
            ax.invert_xaxis()  # seen from the other side: mirrored, world values kept
        fig.canvas.draw()
        box = ax.get_window_extent()
        pt_per_mm = min(box.width / su, box.height / sv) * 72.0 / fig.dpi
        s = _marker_area(u, v, pt_per_mm)
        ax.scatter(u, v, s=s, c=rgba[order], marker="o", linewidths=0)
        ax.set_xlabel("world %s (mm)%s" % (axis[ui], ", mirrored" if sign < 0 else ""))
        ax.set_ylabel("world %s (mm)" % axis[vi])
        ax.set_title("seen from %s%s%s" % ("+" if sign > 0 else "\u2212", axis[w],
                                           " (%s)" % where if where else ""))
        ax.grid(color="0.9", lw=0.5)
        ax.set_axisbelow(True)
    ax.legend(handles=[Line2D([], [], ls="none", marker="o", color=GREY, label="no value")],
              loc="upper right", fontsize=9, framealpha=0.8)
    sm = cm.ScalarMappable(norm=norm, cmap=cmap)
    bar = fig.colorbar(sm, cax=cax, extend="max")
    bar.set_label("non-rigid deformation (mm), %.1f mm and above: red" % RED_MM)
    k = a.summary["colour_pose"]
    if d is not None:
        dd = d[keep]
        seen = np.isfinite(dd)
        text = "%d of %d points with a value, mean %.2f mm, P95 %.2f mm" % (
            seen.sum(), len(dd), np.mean(dd[seen]) if seen.any() else np.nan,
            np.percentile(dd[seen], 95) if seen.any() else np.nan)
    else:
        text = "%d points (colours from the PLY)" % len(xyz)
    fig.suptitle("Fig. 10 — deformation in pose %d on the shapes placed in that pose "
                 "(orthographic)\n%s" % (k, text), fontsize=13)
    fig.savefig(path, dpi=100)
    plt.close(fig)


def figure11_panels(a):
    """Per joint of pose_params.csv, in segment order: {joint, point (None: no value), poses
    (pose numbers with parameters), scores (n, 2), explained (2,), deformation (n,) of the
    point, note}."""
    pp = a.pose_params
    st = a.point_stats
    panels = []
    # In the hand model's segment order (the paper's (a) T1 ... (q) W); unknown names last.
    rank = {n: i for i, n in enumerate(a.segment_names)}
    order = sorted(range(len(pp.joints)), key=lambda j: (rank.get(pp.joints[j], len(rank)), j))
    for j in order:
        name = pp.joints[j]
        par = pp.values[:, j]
        have = np.all(np.isfinite(par), axis=1)
        panel = {"joint": name, "point": None, "poses": pp.poses[have],
                 "scores": np.zeros((0, 2)), "explained": np.full(2, np.nan),
                 "deformation": np.zeros(0), "note": ""}
        panels.append(panel)
        if have.sum() >= 2:
            panel["scores"], panel["explained"], _ = pca(pose_features(par[have]))
        else:
            panel["note"] = "%d pose(s) with parameters" % have.sum()
        if name not in a.segment_names:
            panel["note"] = "no segment %s in points.csv" % name
            continue
        idx = a.segment_points(name)
        point = representative_point(st["count"], st["var_mm2"], idx, a.pose_count)
        panel["point"] = point
        if point is None:
            panel["note"] = panel["note"] or "no point of %s has a value" % name
            continue
        panel["deformation"] = a.counted(point)[have]
    return panels


def figure11(a, path, panels=None):
    plt = pyplot()
    if panels is None:
        panels = figure11_panels(a)
    J = max(len(panels), 1)
    ncols = J if J <= 4 else min(6, int(np.ceil(np.sqrt(J * 1.4))))
    nrows = int(np.ceil(J / ncols))
    fig, axes = plt.subplots(nrows, ncols, figsize=(3.6 * ncols, 3.3 * nrows + 1.1),
                             squeeze=False, constrained_layout=True)
    cmap = plt.get_cmap("jet")
    for ax in axes.flat[len(panels):]:
        ax.set_visible(False)
    for ax, p in zip(axes.flat, panels):
        sc, d = p["scores"], p["deformation"]
        ex = p["explained"]
        head = "%s — point %s" % (p["joint"], p["point"] if p["point"] is not None else "none")
        if np.isfinite(ex).all():
            head += "\nPC1 %.1f %%, PC2 %.1f %% (%d poses)" % (100 * ex[0], 100 * ex[1],
                                                              len(sc))
        ax.set_title(head, fontsize=9.5)
        ax.grid(color="0.9", lw=0.5)
        ax.set_axisbelow(True)
        ax.tick_params(labelsize=8)
        ax.set_xlabel("PC1 (° | mm)", fontsize=8.5)
        ax.set_ylabel("PC2 (° | mm)", fontsize=8.5)
        if len(sc) == 0:
            ax.text(0.5, 0.5, p["note"] or "no poses", ha="center", va="center",
                    transform=ax.transAxes, fontsize=9, color="0.4")
            continue
        if len(d) != len(sc):
            d = np.full(len(sc), np.nan)
        seen = np.isfinite(d)
        ax.scatter(sc[~seen, 0], sc[~seen, 1], s=10, facecolors="none", edgecolors="0.6",
                   linewidths=0.6, label="no value")
        top = float(np.max(d[seen])) if seen.any() else 1.0
        m = ax.scatter(sc[seen, 0], sc[seen, 1], s=12, c=d[seen], cmap=cmap, vmin=0.0,
                       vmax=max(top, 1e-3), linewidths=0)
        # PC2 spans at least a quarter of PC1's range (same units): a joint that moves with one
        # degree of freedom shows as a line, not as its noise blown up to the panel's height.
        rx = float(np.ptp(sc[:, 0])) if len(sc) else 0.0
        ry = float(np.ptp(sc[:, 1])) if len(sc) else 0.0
        if rx > 0 and ry < 0.25 * rx:
            mid = (sc[:, 1].max() + sc[:, 1].min()) / 2
            ax.set_ylim(mid - 0.15 * rx, mid + 0.15 * rx)
        bar = fig.colorbar(m, ax=ax, fraction=0.06, pad=0.02)
        bar.ax.tick_params(labelsize=7)
        bar.set_label("mm", fontsize=8)
        if p["note"]:
            ax.text(0.02, 0.02, p["note"], transform=ax.transAxes, fontsize=7, color="0.4")
    import textwrap
    width = int(3.6 * ncols * 13)  # characters per line at 9 pt
    fig.suptitle("Fig. 11 — each joint's pose parameters (PCA to 2-D) against the "
                 "deformation of one point of its child segment", fontsize=12)
    caption = ("PCA features: 2·(qx, qy, qz)·180/π (about the rotation in degrees about x, y, "
               "z) and tx, ty, tz (mm); qw dropped; centred, not scaled. The point: the largest "
               "variance among the segment's points with a value in at least half the poses "
               "(else the most often seen). Colour: its deformation (mm); hollow grey: poses "
               "where it has none.")
    fig.supxlabel(textwrap.fill(caption, width), fontsize=9, color="0.25")
    fig.savefig(path, dpi=100)
    plt.close(fig)
