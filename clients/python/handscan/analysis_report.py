"""The report of a ``handscan analyze`` output folder: fig9.png, fig10.png, fig11.png and
report.html, written into the folder.

    /usr/bin/python3 -m handscan.analysis_report DIR [--json]

Every input the report uses is read and checked before anything is written, so a bad folder
leaves no half report: a missing file, an array whose shape does not match point_stats.csv and
summary.json, a CSV cell that is not a number... is one line on stderr naming the file and
what is wrong, and exit status 1. With --json, stdout is only {"report": PATH, "figures":
[PATHS]}; progress goes to stderr.

report.html is one page with no external assets (inline CSS, the figures as relative <img>).
"""

import html
import os
import sys
import time

import numpy as np

from . import _report

from .analysis import AnalysisError, open_analysis
from . import analysis_figures as figs

PROG = "handscan.analysis_report"

CSS = _report.CSS


def _log(msg):
    print("%s: %s" % (PROG, msg), file=sys.stderr)


def _e(v):
    return html.escape(str(v))


def fmt(v, digits=3):
    if v is None:
        return "—"
    if isinstance(v, bool):
        return "yes" if v else "no"
    if isinstance(v, (int, np.integer)):
        return "{:,}".format(int(v)).replace(",", "\u2009")
    if isinstance(v, (float, np.floating)):
        if not np.isfinite(v):
            return "—"
        if v != 0 and (abs(v) >= 1e6 or abs(v) < 1e-3):
            return "%.*g" % (digits, v)
        return "%.*f" % (digits, v)
    return str(v)


def percent(share):
    """0.1234 -> '12.3 %', small shares with two significant digits; None/NaN -> '—'."""
    if share is None or not np.isfinite(share):
        return "—"
    v = 100.0 * share
    if v == 0 or abs(v) >= 0.1:
        return "%.1f %%" % v
    return ("%.2g %%" % v) if abs(v) >= 0.001 else "< 0.001 %"


def table(header, rows, left=(0,), total=None):
    """header: column titles (None: none); rows: lists of cell HTML (already escaped)."""
    out = ["<table>"]
    if header:
        out.append("<tr>")
        out += ['<th class="l">%s</th>' % h if i in left else "<th>%s</th>" % h
                for i, h in enumerate(header)]
        out.append("</tr>")
    for r in rows + ([total] if total else []):
        out.append('<tr class="total">' if r is total else "<tr>")
        out += ['<td class="l">%s</td>' % c if i in left else "<td>%s</td>" % c
                for i, c in enumerate(r)]
        out.append("</tr>")
    out.append("</table>")
    return "".join(out)


def html_value(v):
    """Any JSON value as HTML: objects of objects and lists of objects as tables with a column
    per key, other objects as key/value tables, lists of scalars joined."""
    if isinstance(v, dict):
        if v and all(isinstance(x, dict) for x in v.values()):
            cols = list(dict.fromkeys(k for x in v.values() for k in x))
            return table([""] + [_e(c) for c in cols],
                         [[_e(k)] + [html_value(x.get(c)) for c in cols] for k, x in v.items()])
        return table(["key", "value"], [[_e(k), html_value(x)] for k, x in v.items()],
                     left=(0, 1))
    if isinstance(v, list):
        if v and all(isinstance(x, dict) for x in v):
            cols = list(dict.fromkeys(k for x in v for k in x))
            return table([_e(c) for c in cols], [[html_value(x.get(c)) for c in cols] for x in v])
        if all(not isinstance(x, (dict, list)) for x in v):
            return _e(", ".join(fmt(x) for x in v))
        return "<br>".join(html_value(x) for x in v)
    return _e(fmt(v))


def _section_input(a):
    s = a.summary
    rows = [
        ["input", "<code>%s</code>" % _e(s.get("input", "—"))],
        ["poses", "[%d, %d): %s poses" % (a.first_pose, a.end_pose, fmt(a.pose_count))],
        ["segment poses", "from the clip's truth" if s.get("from_truth") else
         "from the markers" if "from_truth" in s else "—"],
        ["radius", "%s mm (a shape point takes the nearest observed triangle within it)"
         % fmt(s.get("radius_mm"), 2)],
        ["shape points", "%s in %d segments" % (fmt(a.point_count), len(a.segments))],
        ["output folder", "<code>%s</code>" % _e(a.path)],
    ]
    shapes = s.get("shapes_from")
    if isinstance(shapes, str) and shapes:
        rows.insert(3, ["shapes", "carved from these poses" if shapes == "carved" else
                        "read from <code>%s</code>" % _e(shapes)])
    return "<h2>Input</h2>" + table(None, rows, left=(0, 1))


def _section_segments(a):
    rows, tot = [], {"points": 0, "candidates": 0, "carved": 0}
    for g in a.segments:
        share = g.get("observed_share")
        rows.append([_e(g["name"]), fmt(g["points"]),
                     percent(share) if isinstance(share, (int, float)) else "—",
                     fmt(g.get("candidates")), fmt(g.get("carved"))])
        for k in tot:
            tot[k] += g.get(k) or 0
    shares = [(g["points"], g.get("observed_share")) for g in a.segments]
    w = sum(p for p, sh in shares if isinstance(sh, (int, float)))
    mean = sum(p * sh for p, sh in shares if isinstance(sh, (int, float))) / w if w else None
    total = ["all", fmt(tot["points"]), percent(mean) if mean is not None else "—",
             fmt(tot["candidates"]), fmt(tot["carved"])]
    return ("<h2>Segments</h2><p><i>points</i>: the points of the segment's shape; "
            "<i>observed share</i>: how much of the segment some pose observed; "
            "<i>candidates</i> and <i>carved</i>: the points PPP carving started from and "
            "those it carved away (summary.json's figures).</p>"
            + table(["segment", "points", "observed share", "candidates", "carved"], rows,
                    total=total))


def _section_deformation(a):
    d = a.summary.get("deformation")
    if not isinstance(d, dict):
        return "<h2>Deformation</h2><p class=muted>summary.json has no deformation block.</p>"
    n, nb = d.get("values"), d.get("boundary_values")
    counted = n - nb if isinstance(n, int) and isinstance(nb, int) else None
    paper = d.get("paper_rule_values")
    rows = [["values (point × pose)", fmt(paper) if paper is not None else "—", fmt(n),
             fmt(counted) if counted is not None else "—"],
            ["mean (mm)", fmt(d.get("paper_rule_mean_mm")), fmt(d.get("mean_mm")),
             fmt(d.get("mean_mm_no_boundary"))],
            ["P95 (mm)", fmt(d.get("paper_rule_p95_mm")), fmt(d.get("p95_mm")),
             fmt(d.get("p95_mm_no_boundary"))]]
    away = d.get("facing_away_values")
    return ("<h2>Deformation</h2><p>The distance from each shape point to the nearest observed "
            "triangle of a pose, over the %s poses, where a triangle lies within the radius "
            "(the paper's rule). Of those, %s values belong to points facing away from the "
            "camera that observed their nearest triangle — a side that view did not see, "
            "measured through the finger or palm — and %s more came from a boundary edge or "
            "vertex of the observed mesh, where the surface was cut off rather than deformed. "
            "The figures, the statistics and the R² use the <i>counted</i> values, neither of "
            "these; deformation.npy keeps all of the paper's rule (docs/analysis.md).</p>"
            % (fmt(a.pose_count), fmt(away) if away is not None else "—", fmt(nb))
            + table(["", "the paper's rule", "facing their camera", "counted (also not "
                     "boundary-nearest)"], rows))


# The per-segment figures of summary.json's "truth" (evaluation/analysis_truth.h): the key
# (a path into the segment's object) and the column's heading.
TRUTH_COLUMNS = [
    (("values",), "counted values"),
    (("rigid_p95_mm_no_boundary",), "P95 where the skin is rigid (mm)"),
    (("correlation",), "r against nonrigid_mm"),
    (("distance", "mae_mm"), "MAE against the true distance (mm)"),
    (("distance", "skin_inside_share"), "skin inside the shape"),
    (("signed", "mae_mm"), "MAE, signed (mm)"),
    (("one_sided", "points"), "deforming points"),
    (("one_sided", "values"), "their values"),
    (("one_sided", "correlation"), "r, one-sided"),
    (("one_sided", "mae_mm"), "MAE, one-sided (mm)"),
    (("one_sided", "paper_correlation"), "r, the paper's deformation against one-sided"),
]


def _truth_cell(seg, path):
    v = seg
    for key in path:
        if not isinstance(v, dict) or key not in v:
            return "—"
        v = v[key]
    return html_value(v)


def _section_truth(a):
    t = a.summary.get("truth")
    if t is None:
        return ""
    segs = [s for s in t.get("segments", []) if isinstance(s, dict)]
    rows = [[_e(s.get("segment", "—"))] + [_truth_cell(s, p) for p, _ in TRUTH_COLUMNS]
            for s in segs]
    # Figures this report does not know yet, per segment and overall, as summary.json has them.
    known = {p[0] for p, _ in TRUTH_COLUMNS} | {"segment"}
    extra = {s.get("segment", "#%d" % i): {k: v for k, v in s.items() if k not in known}
             for i, s in enumerate(segs)}
    extra = {k: v for k, v in extra.items() if v}
    overall = {k: v for k, v in t.items() if k != "segments"}
    return ("<h2>Against the truth</h2><p>The clip carries truth (simulated skin). Per segment: "
            "the counted values, the P95 of the deformation where the truth skin is rigid, and "
            "the correlation of the counted values with the truth's <code>nonrigid_mm</code>; "
            "the mean absolute difference of each counted value from the shape point's true "
            "distance to the skin along its normal, and the share of those values where the "
            "truth skin lies inside the shape (the shape is then not the smallest envelope of "
            "the skin), and of the signed values from the signed distance; then the measured "
            "one-sided deformation (each counted signed value less the point's smallest) against "
            "the truth's, which is what the smallest envelope measures (each point's true "
            "displacement along the shape's normal minus its smallest over the poses), over the "
            "points whose one-sided truth exceeds %s mm in some pose: Pearson's r and the mean "
            "absolute difference; and the r of the paper's deformation (unsigned, from the "
            "carved shape) against the same truth.</p>"
            % fmt(t.get("one_sided_point_mm", 0.5))
            + table(["segment"] + [h for _, h in TRUTH_COLUMNS], rows)
            + ("<p>Other figures per segment:</p>" + html_value(extra) if extra else "")
            + html_value(overall))


def _section_r2(a):
    rows = []
    for r in a.r2:
        rows.append([_e(r["segment"]), _e(r["joints"]), fmt(r["points"]),
                     fmt(r["r2_cv"]), fmt(r["r2_mean_share"])])
    return ("<h2>Is the deformation fixed by the pose?</h2><p><i>R² (cross-validated)</i> is "
            "the share of the variance of each point's deformation, over the poses, that is "
            "predicted on held-out poses from the pose parameters of the joints at either end "
            "of its segment. <i>Mean share</i> is the share a per-point mean alone explains "
            "(a point that deforms the same in every pose); an R² well above it says the pose "
            "determines the deformation there, one near it that it does not.</p>"
            + table(["segment", "joints", "points", "R² (cross-validated)", "mean share"],
                    rows, left=(0, 1)))


def _section_figures(a, panels):
    f11 = []
    for p in panels:
        ex = p["explained"]
        f11.append([_e(p["joint"]), "—" if p["point"] is None else str(p["point"]),
                    fmt(len(p["scores"])), percent(ex[0]), percent(ex[1]), _e(p["note"])])
    k = a.summary["colour_pose"]
    return (
        "<h2>Figures</h2>"
        '<figure><img src="fig9.png" alt="Figure 9"><figcaption><b>Fig. 9.</b> Per shape point, '
        "in index order (the segments T1 … W in the hand model's order, boundaries as vertical "
        "lines): (a) the mean deformation (mm) over the poses with a value, (b) its variance "
        "(mm²), (c) the number of poses with a value (from <code>point_stats.csv</code>)."
        "</figcaption></figure>"
        '<figure><img src="fig10.png" alt="Figure 10"><figcaption><b>Fig. 10.</b> Pose %d: the '
        "shapes placed in that pose's world coordinates (<code>%s</code>), each point coloured "
        "by its deformation, 0 mm blue to 4.3 mm and above red, grey where it has none; two "
        "orthographic views along the world axis the hand is thinnest along, far points drawn "
        "first.</figcaption></figure>"
        '<figure><img src="fig11.png" alt="Figure 11"><figcaption><b>Fig. 11.</b> For each '
        "joint (named by its child segment): its pose parameters over the poses that have "
        "them, reduced to 2-D by PCA, coloured by the deformation (mm) of one point of the "
        "child segment: the point with the largest variance among those with a value in at "
        "least half the poses (else the most often seen). PCA features: 2·(qx, qy, qz)·180/π, "
        "about the rotation in degrees about x, y, z, and tx, ty, tz in mm, so that 1° and 1 mm "
        "weigh alike; qw is dropped (fixed by the others, w ≥ 0); centred, not scaled. Hollow "
        "grey: poses where the point has no value.</figcaption></figure>"
        % (k, _e(a.colour_ply_name()))
        + table(["joint", "point", "poses with parameters", "PC1 explains", "PC2 explains",
                 "note"], f11, left=(0, 5)))


def _section_stages(a):
    st = a.summary.get("stages")
    if not isinstance(st, list) or not st:
        return ""
    rows = [[_e(s.get("name", "?")), fmt(s.get("seconds"), 2)] for s in st
            if isinstance(s, dict)]
    total = sum(s.get("seconds") or 0 for s in st if isinstance(s, dict)
                and isinstance(s.get("seconds"), (int, float)))
    return ("<h2>Stage timings</h2>"
            + table(["stage", "seconds"], rows, total=["total", fmt(float(total), 2)]))


NOTES = """<h2>Reading these numbers</h2><div class="note"><p><b>One-sided.</b> PPP carving
removes from each segment whatever some pose saw as empty space, so its shape is the
intersection of the shapes of all poses, the smallest envelope (the paper's Fig. 5): the same
as the surface observed in a pose, or smaller. Every observed surface lies on or outside the
shape, and a measured deformation is a distance &ge; 0 outward from the most pressed-in state
the poses showed, not a signed displacement from a rest shape.</p>
<p><b>Unobserved parts are absent.</b> Where no pose saw a segment's surface, its shape has no
points: nothing is filled in or extrapolated. Fig. 9 (c) and the observed share say how much of
each segment was seen, and how often.</p></div>"""


def build_html(a, panels):
    title = "handscan analysis — %s" % os.path.basename(a.path)
    parts = ["<!DOCTYPE html><html lang=en><head><meta charset=utf-8>",
             "<title>%s</title><style>%s</style></head><body>" % (_e(title), CSS),
             "<h1>%s</h1><p class=muted>Written %s by <code>python3 -m %s</code> from the "
             "output of <code>handscan analyze</code>.</p>"
             % (_e(title), time.strftime("%Y-%m-%d %H:%M"), PROG),
             _section_input(a), _section_segments(a), _section_deformation(a),
             _section_truth(a), _section_r2(a), _section_figures(a, panels),
             _section_stages(a), NOTES, "</body></html>\n"]
    return "\n".join(p for p in parts if p)


def write_report(path, log=_log):
    """Writes fig9.png, fig10.png, fig11.png, report.html into the folder; returns
    (report path, [figure paths]). Raises AnalysisError for bad input, before writing."""
    a = open_analysis(path)
    # Read and check everything first: a bad folder gets no half report.
    for attr in ("points", "point_stats", "deformation", "pose_params", "r2"):
        getattr(a, attr)
    a.colour_shape()
    log("%s: %d points, %d segments, %d poses, %d joints"
        % (a.path, a.point_count, len(a.segments), a.pose_count, len(a.pose_params.joints)))
    panels = figs.figure11_panels(a)
    return _report.write_figures_and_page(
        [(a.file("fig9.png"), lambda out: figs.figure9(a, out)),
         (a.file("fig10.png"), lambda out: figs.figure10(a, out)),
         (a.file("fig11.png"), lambda out: figs.figure11(a, out, panels))],
        a.file("report.html"), lambda _: build_html(a, panels), log, timed=True)


def main(argv=None):
    return _report.report_main(
        argv, PROG,
        "Figures 9-11 and report.html of a handscan analyze output folder, written into it",
        "dir", "the folder `handscan analyze ... --out DIR` wrote", write_report, AnalysisError)


if __name__ == "__main__":
    sys.exit(main())
