"""The report of a ``handscan calibrate`` run: calibration_rms.png, calibration_coverage.png,
calibration_layout.png and calibration_report.html, written beside the calibration's JSON
record (``<stem>_calibration.json``, next to the rig.yaml it describes).

    /usr/bin/python3 -m handscan.calibration_report RIG_calibration.json [--json]

The record is read and checked before anything is written: a missing field or a coverage map
of the wrong shape is one line on stderr naming the file and the field, and exit status 1.
With --json, stdout is only {"report": PATH, "figures": [PATHS]}.
"""

import html
import json
import os
import sys
import time

import numpy as np

from . import _report

PROG = "handscan.calibration_report"

CSS = _report.CSS

CAMERA_FIELDS = ("name", "role", "calibrated", "problem", "views", "corners", "dropped",
                 "rms_px", "coverage", "sigma_center_mm", "sigma_rotation_deg", "coverage_map")
TOP_FIELDS = ("date", "input", "board", "frame_sets", "frame_sets_used", "observations",
              "dropped", "rms_px", "complete", "projector", "warnings", "cameras")


class CalibrationReportError(Exception):
    pass


def _log(msg):
    print("%s: %s" % (PROG, msg), file=sys.stderr)


def _e(v):
    return html.escape(str(v))


def load_record(path):
    """The calibration record, checked: raises CalibrationReportError naming the field."""
    try:
        with open(path, encoding="utf-8") as f:
            rec = json.load(f)
    except OSError as e:
        raise CalibrationReportError("%s: cannot read (%s)" % (path, e.strerror or e))
    except ValueError as e:
        raise CalibrationReportError("%s: not JSON (%s)" % (path, e))
    if not isinstance(rec, dict):
        raise CalibrationReportError("%s: expected a JSON object" % path)
    for k in TOP_FIELDS:
        if k not in rec:
            raise CalibrationReportError("%s: %s: missing" % (path, k))
    if not isinstance(rec["cameras"], list) or not rec["cameras"]:
        raise CalibrationReportError("%s: cameras: expected a non-empty list" % path)
    shape = None
    for i, c in enumerate(rec["cameras"]):
        for k in CAMERA_FIELDS:
            if k not in c:
                raise CalibrationReportError("%s: cameras[%d].%s: missing" % (path, i, k))
        m = np.asarray(c["coverage_map"], dtype=float)
        if m.ndim != 2 or (shape is not None and m.shape != shape):
            raise CalibrationReportError("%s: cameras[%d].coverage_map: expected rows of equal "
                                         "length like the others, got shape %s"
                                         % (path, i, m.shape))
        shape = m.shape
    return rec


def figure_rms(rec, out):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    cams = rec["cameras"]
    names = [c["name"] for c in cams]
    rms = [c["rms_px"] if c["calibrated"] else 0 for c in cams]
    colours = ["#c0392b" if not c["calibrated"] else ("#e0a000" if c["problem"] else "#2c7fb8")
               for c in cams]
    fig, ax = plt.subplots(figsize=(12, 3.6))
    ax.bar(range(len(cams)), rms, color=colours)
    limit = rec.get("max_rms_px")
    if limit:
        ax.axhline(limit, color="#c0392b", lw=1, ls="--", label="flag above %.2f px" % limit)
        ax.legend(loc="upper right")
    for i, c in enumerate(cams):
        if not c["calibrated"]:
            ax.text(i, 0.005, "not calibrated", rotation=90, ha="center", va="bottom",
                    fontsize=7, color="#c0392b")
    ax.set_xticks(range(len(cams)))
    ax.set_xticklabels(names, rotation=90, fontsize=7)
    ax.set_ylabel("reprojection RMS (px)")
    ax.set_title("Reprojection RMS per camera, %d corners" % rec["observations"])
    fig.tight_layout()
    fig.savefig(out, dpi=110)
    plt.close(fig)


def figure_coverage(rec, out):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    cams = rec["cameras"]
    cols = 8
    rows = (len(cams) + cols - 1) // cols
    fig, axes = plt.subplots(rows, cols, figsize=(cols * 1.6, rows * 1.35), squeeze=False)
    vmax = max(1.0, max(float(np.max(c["coverage_map"])) for c in cams))
    for i, ax in enumerate(axes.flat):
        ax.set_xticks([])
        ax.set_yticks([])
        if i >= len(cams):
            ax.axis("off")
            continue
        c = cams[i]
        m = np.asarray(c["coverage_map"], dtype=float)
        ax.imshow(np.log1p(m), cmap="viridis", vmin=0, vmax=np.log1p(vmax),
                  interpolation="nearest")
        ax.set_title("%s %.0f%%" % (c["name"], 100 * c["coverage"]), fontsize=7,
                     color="#c0392b" if (not c["calibrated"] or c["problem"]) else "#222")
    fig.suptitle("Where each camera saw board corners (image cells, log count)", fontsize=10)
    fig.tight_layout()
    fig.savefig(out, dpi=110)
    plt.close(fig)


def figure_layout(rec, out):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    cams = [c for c in rec["cameras"] if c["calibrated"] and "center_mm" in c]
    fig = plt.figure(figsize=(7, 6))
    ax = fig.add_subplot(projection="3d")
    if cams:
        p = np.array([c["center_mm"] for c in cams])
        rms = np.array([c["rms_px"] for c in cams])
        sc = ax.scatter(p[:, 0], p[:, 1], p[:, 2], c=rms, cmap="viridis", s=30)
        for c, q in zip(cams, p):
            if "axis" in c:
                a = np.asarray(c["axis"]) * 120
                ax.plot([q[0], q[0] + a[0]], [q[1], q[1] + a[1]], [q[2], q[2] + a[2]],
                        color="#999", lw=0.7)
            ax.text(q[0], q[1], q[2], c["name"].replace("cam_", ""), fontsize=6)
        fig.colorbar(sc, ax=ax, shrink=0.6, label="RMS (px)")
    pc = rec.get("projector_calibration")
    if isinstance(pc, dict) and "center_mm" in pc:
        q = np.asarray(pc["center_mm"])
        a = np.asarray(pc["axis"]) * 150
        ax.scatter([q[0]], [q[1]], [q[2]], marker="^", color="#8e44ad", s=60, label="projector")
        ax.plot([q[0], q[0] + a[0]], [q[1], q[1] + a[1]], [q[2], q[2] + a[2]], color="#8e44ad",
                lw=1)
    o = rec.get("table_origin_mm")
    if o:
        ax.scatter([o[0]], [o[1]], [o[2]], marker="s", color="#c0392b", s=40,
                   label="table board origin")
    if ax.get_legend_handles_labels()[0]:
        ax.legend(loc="upper left", fontsize=8)
    ax.set_xlabel("x (mm)")
    ax.set_ylabel("y (mm)")
    ax.set_zlabel("z (mm)")
    ax.set_title("Camera centres and viewing directions (world frame)")
    fig.tight_layout()
    fig.savefig(out, dpi=110)
    plt.close(fig)


def _fmt(v, digits=3):
    if isinstance(v, bool):
        return "yes" if v else "no"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        return "%.*f" % (digits, v)
    return str(v)


def build_html(rec, figures):
    title = "handscan calibration — %s" % os.path.basename(rec["input"].rstrip("/"))
    rows = []
    for c in rec["cameras"]:
        cls = "bad" if not c["calibrated"] else ("warn" if c["problem"] else "")
        cells = [_e(c["name"]), _e(c["role"]), _fmt(c["views"]), _fmt(c["corners"]),
                 _fmt(c["dropped"]),
                 _fmt(c["rms_px"]) if c["calibrated"] else "—",
                 "%.0f %%" % (100 * c["coverage"]),
                 _fmt(c["sigma_center_mm"], 4) if c["calibrated"] else "—",
                 _fmt(c["sigma_rotation_deg"], 5) if c["calibrated"] else "—",
                 _e(c["problem"])]
        rows.append('<tr class="%s">' % cls + "".join(
            ('<td class="l">%s</td>' if i in (0, 1, 9) else "<td>%s</td>") % x
            for i, x in enumerate(cells)) + "</tr>")
    head = "".join(("<th class=l>%s</th>" if i in (0, 1, 9) else "<th>%s</th>") % h
                   for i, h in enumerate(["camera", "role", "views", "corners", "dropped",
                                          "RMS px", "coverage", "σ centre mm", "σ rotation °",
                                          "problem"]))
    warnings = "".join("<li>%s</li>" % _e(w) for w in rec["warnings"])
    summary = [("date", rec["date"]), ("input", rec["input"]), ("board", rec["board"]),
               ("frame sets used", "%d of %d" % (rec["frame_sets_used"], rec["frame_sets"])),
               ("corners", "%d (%d dropped as outliers)" % (rec["observations"], rec["dropped"])),
               ("reprojection RMS", "%.3f px" % rec["rms_px"]),
               ("all cameras calibrated", _fmt(rec["complete"])),
               ("projector", rec["projector"])]
    projector = _projector_html(rec.get("projector_calibration"))
    parts = ["<!DOCTYPE html><html lang=en><head><meta charset=utf-8>",
             "<title>%s</title><style>%s</style></head><body>" % (_e(title), CSS),
             "<h1>%s</h1><p class=muted>Written %s by <code>python3 -m %s</code> from the "
             "record of <code>handscan calibrate</code>.</p>"
             % (_e(title), time.strftime("%Y-%m-%d %H:%M"), PROG),
             "<table>" + "".join("<tr><th class=l>%s</th><td class=l>%s</td></tr>"
                                 % (_e(k), _e(v)) for k, v in summary) + "</table>",
             ("<div class=note><b>Warnings</b><ul>%s</ul></div>" % warnings) if warnings else "",
             "<h2>Cameras</h2><table><tr>%s</tr>%s</table>" % (head, "".join(rows)),
             "<p class=muted>σ: the largest standard deviation of the camera's centre and "
             "orientation from the bundle adjustment's covariance, scaled by the residuals.</p>",
             projector]
    captions = {"calibration_rms.png": "Reprojection RMS per camera; red: not calibrated, "
                                       "amber: flagged.",
                "calibration_coverage.png": "Board corners per image cell: where the distortion "
                                            "was measured, and where it is extrapolated.",
                "calibration_layout.png": "The calibrated cameras in the world frame set by "
                                          "the table board."}
    parts.append("<h2>Figures</h2>")
    for f in figures:
        name = os.path.basename(f)
        parts.append("<figure><img src=\"%s\" alt=\"%s\"><figcaption>%s</figcaption></figure>"
                     % (_e(name), _e(name), _e(captions.get(name, ""))))
    parts.append("</body></html>\n")
    return "\n".join(p for p in parts if p)


def _projector_html(pc):
    """The projector's section: its figures and each projector-lit frame set's."""
    if not isinstance(pc, dict):
        return ""
    rows = []
    for s in pc.get("sets", []):
        used = s.get("used", False)
        cls = "" if used else ("bad" if s.get("problem") else "warn")
        cells = [_fmt(s["frame_set"]), _fmt(s["board_set"]), _fmt(s["views"]),
                 _fmt(s.get("observations", 0)),
                 _fmt(s["rms_px"]) if "rms_px" in s else "—", _fmt(used),
                 _e(s.get("problem", ""))]
        rows.append('<tr class="%s">' % cls + "".join(
            ('<td class="l">%s</td>' if i == 6 else "<td>%s</td>") % x
            for i, x in enumerate(cells)) + "</tr>")
    head = "".join("<th>%s</th>" % h for h in ["lit set", "room-lit set", "views", "centres",
                                                  "RMS px", "used", "problem"])
    warnings = "".join("<li>%s</li>" % _e(w) for w in pc.get("warnings", []))
    summary = [("frame sets used", "%d of %d projector-lit" % (pc["frame_sets_used"],
                                                                pc["lit_frame_sets"])),
               ("stripe centres", "%d (%d dropped as outliers)" % (pc["observations"],
                                                                   pc["dropped"])),
               ("column RMS", "%.3f px" % pc["rms_px"])]
    rows_fitted = bool(pc.get("rows"))
    if rows_fitted:
        summary.append(("the pattern's edges", "%d points (%d dropped), RMS %.2f rows"
                        % (pc["edge_points"], pc.get("edge_dropped", 0), pc["edge_rms_rows"])))
    summary += [("σ centre" if rows_fitted else "σ centre across the stripes",
                 "%.4f mm" % pc["sigma_center_mm"]),
                ("σ orientation", "%.5f °" % pc["sigma_rotation_deg"])]
    if "fy" in pc:
        summary.append(("fx, fy, cx, cy", "%.2f, %.2f, %.2f, %.2f px"
                        % (pc["fx"], pc["fy"], pc["cx"], pc["cy"])))
    else:
        summary.append(("fx, cx", "%.2f, %.2f px" % (pc["fx"], pc["cx"])))
    summary.append(("held at the nominal", "%s (from %s)" % (pc["held"], pc["nominal"])))
    return "".join([
        "<h2>Projector</h2><table>",
        "".join("<tr><th class=l>%s</th><td class=l>%s</td></tr>" % (_e(k), _e(v))
                for k, v in summary),
        "</table>",
        ("<div class=note><b>Warnings</b><ul>%s</ul></div>" % warnings) if warnings else "",
        "<table><tr>%s</tr>%s</table>" % (head, "".join(rows)),
        "<p class=muted>The stripes give the projector column only; the projector's position "
        "along its stripes, fy and cy change no light surface and come from the pattern's top "
        "and bottom edges, where the board caught them, else from the nominal.</p>"])


def write_report(record_path, log=_log):
    rec = load_record(record_path)
    out_dir = os.path.dirname(os.path.abspath(record_path))
    return _report.write_figures_and_page(
        [(os.path.join(out_dir, name), lambda out, draw=draw: draw(rec, out))
         for name, draw in (("calibration_rms.png", figure_rms),
                            ("calibration_coverage.png", figure_coverage),
                            ("calibration_layout.png", figure_layout))],
        os.path.join(out_dir, "calibration_report.html"), lambda figures: build_html(rec, figures),
        log)


def main(argv=None):
    return _report.report_main(
        argv, PROG,
        "Figures and calibration_report.html of a handscan calibrate record, written beside it",
        "record", "the <stem>_calibration.json handscan calibrate wrote", write_report,
        CalibrationReportError)


if __name__ == "__main__":
    sys.exit(main())
