#!/usr/bin/python3
"""What each of the simulator's effects costs the pipeline (docs/sim.md, "What each effect costs").

Renders one clip per row with `handscan sim generate` (the `ideal` preset, the `realistic` one,
and `ideal` with one physical model on), runs `handscan process --json` on it against its
truth, and prints one row per clip: the marker stage (RMS, labels correct, segments' median
rotation and translation error), the one-shot scan (depth RMS, share of the lit and visible
pixels decoded, share of the decoded more than 2 mm off the surface) and the fused mesh's
completeness (the share of the skin the decoded views see lit within 1 mm of it), with the
rendering time per frame.

With --analysis, each row also renders a survey clip (--motion survey, --survey-poses poses,
detail 1), processes it, analyses it measured and --from-truth, and adds the shapes' Chamfer
distance and the deformation's MAE between the two (`handscan analyze compare`) and the
one-sided deformation against the truth's (the median and the worst over the segments of
their correlation and MAE).

With --calibration ROW=CLIP (a board clip of the same seed's rig, `sim generate --target
charuco`), that row's clips are processed with the rig `handscan calibrate` estimates from
CLIP (DIR/ROW.calibration/rig.yaml, kept and reused), and the row adds the calibration's
reprojection RMS and its cameras' worst centre and orientation error against the board
clip's truth (`handscan calibrate compare`).

  effects_table.py --handscan build/clients/handscan/handscan --out DIR
                   [--width 1600] [--height 1200] [--poses 3] [--cameras 39]
                   [--rows ideal,realistic,lens,...] [--analysis] [--survey-poses 6]
                   [--calibration ROW=CLIP ...] [--reuse] [--json]

Progress goes to stderr; stdout holds the table (Markdown), or with --json one JSON document.
Each clip and its processed folder stay under DIR (DIR/<row>, DIR/<row>.processed), and
beside each clip what `sim generate --json` said (<clip>.generate.json). With --reuse a clip
that has it is not rendered again (the rendering time is the first run's): the processing and
the analyses run again, for a new pipeline on the same clips.
"""
import argparse
import json
import os
import statistics
import subprocess
import sys
import time

MODELS = ["lens", "scatter", "sensor", "projection", "room", "motion_blur", "deformation",
          "surface"]
ROWS = ["ideal", "realistic"] + MODELS


def figure(doc, *path):
    for key in path:
        if not isinstance(doc, dict) or key not in doc:
            return None
        doc = doc[key]
    return doc if isinstance(doc, (int, float)) else None


def percent(part, whole):
    return None if part is None or not whole else 100.0 * part / whole


def scaled(v, k):
    return None if v is None else v * k


COLUMNS = [  # (heading, its figure from process's JSON, format)
    ("marker RMS (mm)", lambda j: figure(j, "truth", "marker_rms_mm"), "{:.3f}"),
    ("labels correct (%)", lambda j: percent(figure(j, "truth", "labels_correct"),
                                             figure(j, "truth", "labelled")), "{:.1f}"),
    ("segment rotation (°, median)", lambda j: figure(j, "truth", "rotation_median_deg"),
     "{:.3f}"),
    ("segment translation (mm, median)", lambda j: figure(j, "truth", "translation_median_mm"),
     "{:.3f}"),
    ("one-shot RMS (mm)", lambda j: figure(j, "oneshot", "truth", "depth_rms_mm"), "{:.3f}"),
    ("decoded (% of lit, visible)",
     lambda j: scaled(figure(j, "oneshot", "truth", "lit_visible_decoded"), 100), "{:.1f}"),
    ("beyond 2 mm (% of decoded)",
     lambda j: scaled(figure(j, "oneshot", "truth", "decoded_off_surface_2mm"), 100), "{:.3f}"),
    ("fused mesh (% of lit skin within 1 mm)",
     lambda j: scaled(figure(j, "oneshot", "truth", "fused_complete"), 100), "{:.1f}"),
]

CALIBRATION_COLUMNS = [  # (heading, its figure from the calibration's record and comparison)
    ("calibration RMS (px)", lambda c, d: figure(c, "rms_px"), "{:.3f}"),
    ("camera centres (mm, worst)", lambda c, d: figure(d, "worst_center_mm"), "{:.3f}"),
    ("camera orientations (°, worst)", lambda c, d: figure(d, "worst_rotation_deg"), "{:.3f}"),
    # Against the five-coefficient model's best fit of the clip's lens (calibrate compare --clip;
    # none without a thin prism): what the calibration's σ covers.
    ("orientations vs the model's best fit (°, worst)",
     lambda c, d: figure(d, "model_fit", "worst_rotation_deg"), "{:.3f}"),
]

ANALYSIS_COLUMNS = [  # (heading, key of measure_analysis's result, format)
    ("shapes' Chamfer vs --from-truth (mm)", "chamfer_mm", "{:.3f}"),
    ("deformation MAE vs --from-truth (mm)", "mae_mm", "{:.3f}"),
    ("one-sided r vs truth (median, worst)", "one_sided_r", "{}"),
    ("one-sided MAE vs truth (mm, median, worst)", "one_sided_mae", "{}"),
]


def run_json(cmd):
    r = subprocess.run(cmd, capture_output=True, text=True)
    if r.returncode != 0:
        raise RuntimeError("%s: exit %d\n%s" % (" ".join(cmd), r.returncode, r.stderr[-2000:]))
    return json.loads(r.stdout)


def generate(args, clip, options):
    """`sim generate --json` into clip, or with --reuse what it said the first time."""
    record = clip + ".generate.json"
    if args.reuse and os.path.exists(record) and os.path.isdir(clip):
        with open(record) as f:
            return json.load(f)
    t0 = time.monotonic()
    gen = run_json([args.handscan, "sim", "generate", "--out", clip, "--width", str(args.width),
                    "--height", str(args.height), "--cameras", str(args.cameras), "--force",
                    "--json"] + options)
    gen.setdefault("seconds", time.monotonic() - t0)
    with open(record, "w") as f:
        json.dump(gen, f)
    return gen


def process(args, clip, rig):
    """`handscan process --json` of clip into <clip>.processed, on `rig` when given."""
    return run_json([args.handscan, "process", clip, "--out", clip + ".processed", "--force",
                     "--json"] + (["--rig", rig] if rig else []))


def row_options(row):
    if row in ("ideal", "realistic"):
        return ["--preset", row]
    return ["--preset", "ideal", "--effects", row]


def calibrate(args, row, board_clip):
    """The rig `handscan calibrate` estimates from board_clip, and its figures."""
    out = os.path.join(args.out, row + ".calibration")
    rig = os.path.join(out, "rig.yaml")
    if not os.path.exists(rig):
        print("effects_table: %s: calibrating from %s" % (row, board_clip), file=sys.stderr,
              flush=True)
        run_json([args.handscan, "calibrate", board_clip, "--out", rig, "--projector", "--force",
                  "--json"])
    with open(os.path.join(out, "rig_calibration.json")) as f:
        record = json.load(f)
    compared = run_json([args.handscan, "calibrate", "compare", rig,
                         os.path.join(board_clip, "truth", "rig.yaml"), "--clip", board_clip,
                         "--json"])
    return rig, {h: get(record, compared) for h, get, _ in CALIBRATION_COLUMNS}


def measure_analysis(args, row, rig):
    clip = os.path.join(args.out, row + ".survey")
    generate(args, clip, ["--poses", str(args.survey_poses), "--detail", "1", "--motion",
                          "survey"] + row_options(row))
    process(args, clip, rig)
    measured = run_json([args.handscan, "analyze", clip + ".processed", "--out",
                         clip + ".measured", "--force", "--no-report", "--json"])
    run_json([args.handscan, "analyze", clip, "--from-truth", "--out", clip + ".truth", "--force",
              "--no-report", "--json"])
    compared = run_json([args.handscan, "analyze", "compare", clip + ".measured", clip + ".truth",
                         "--json"])
    r, mae = [], []
    for seg in (measured.get("truth") or {}).get("segments", []):
        o = seg.get("one_sided") or {}
        if isinstance(o.get("correlation"), (int, float)) and o.get("values", 0) >= 100:
            r.append(o["correlation"])
            mae.append(o["mae_mm"])
    return {"chamfer_mm": figure(compared, "chamfer_mm"), "mae_mm": figure(compared, "mae_mm"),
            "one_sided_r": "%.2f, %.2f" % (statistics.median(r), min(r)) if r else None,
            "one_sided_mae": "%.2f, %.2f" % (statistics.median(mae), max(mae)) if mae else None}


def measure(args, row):
    clip = os.path.join(args.out, row)
    result = {"row": row}
    rig = None
    if row in args.calibrations:
        rig, figures = calibrate(args, row, args.calibrations[row])
        result.update(figures)
        result["rig"] = rig
    gen = generate(args, clip, ["--poses", str(args.poses)] + row_options(row))
    proc = process(args, clip, rig)
    frames = args.poses * args.cameras
    result["render_ms_per_frame"] = 1000 * gen["seconds"] / frames
    for heading, get, _ in COLUMNS:
        result[heading] = get(proc)
    if args.analysis:
        figures = measure_analysis(args, row, rig)
        for heading, key, _ in ANALYSIS_COLUMNS:
            result[heading] = figures[key]
    return result


def table(args, results):
    columns = list(COLUMNS)
    if args.calibrations:
        columns = CALIBRATION_COLUMNS + columns
    if args.analysis:
        columns += ANALYSIS_COLUMNS
    headings = ["effects"] + [c[0] for c in columns] + ["render (ms a frame)"]
    lines = ["| " + " | ".join(headings) + " |", "|" + "---|" * len(headings)]
    for r in results:
        name = r["row"] if r["row"] in ("ideal", "realistic") else "ideal + " + r["row"]
        if "rig" in r:
            name += " (estimated rig)"
        cells = [name]
        for heading, _, fmt in columns:
            v = r.get(heading)
            cells.append("–" if v is None else fmt.format(v))
        cells.append("{:.0f}".format(r["render_ms_per_frame"]))
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def main(argv):
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--handscan", required=True, help="the handscan program")
    p.add_argument("--out", required=True, help="folder for the clips (created)")
    p.add_argument("--width", type=int, default=1600)
    p.add_argument("--height", type=int, default=1200)
    p.add_argument("--poses", type=int, default=3)
    p.add_argument("--cameras", type=int, default=39)
    p.add_argument("--rows", default=",".join(ROWS),
                   help="comma-separated, of: " + " ".join(ROWS))
    p.add_argument("--analysis", action="store_true",
                   help="also a survey clip per row, analysed measured and from the truth")
    p.add_argument("--survey-poses", type=int, default=6)
    p.add_argument("--calibration", action="append", default=[], metavar="ROW=CLIP",
                   help="process ROW's clips with the rig calibrated from the board clip CLIP")
    p.add_argument("--reuse", action="store_true",
                   help="do not render again a clip an earlier run rendered")
    p.add_argument("--json", action="store_true", help="one JSON document on stdout")
    args = p.parse_args(argv)
    args.calibrations = {}
    for item in args.calibration:
        row, sep, clip = item.partition("=")
        if not sep or row not in ROWS or not os.path.isdir(clip):
            p.error("--calibration: expected ROW=CLIP, ROW one of %s and CLIP a board clip's "
                    "folder, got %r" % (" ".join(ROWS), item))
        args.calibrations[row] = clip
    rows = [r for r in args.rows.split(",") if r]
    unknown = [r for r in rows if r not in ROWS]
    if unknown or not rows:
        p.error("--rows: unknown row %r (one of: %s)" % (unknown[0] if unknown else "",
                                                          " ".join(ROWS)))
    for name in ("poses", "cameras", "width", "height", "survey_poses"):
        value = getattr(args, name)
        if value < 1:
            p.error("--%s: must be positive, got %d" % (name.replace("_", "-"), value))
    os.makedirs(args.out, exist_ok=True)
    results = []
    for i, row in enumerate(rows):
        print("effects_table: %s (%d/%d)" % (row, i + 1, len(rows)), file=sys.stderr, flush=True)
        try:
            results.append(measure(args, row))
        except RuntimeError as e:
            print("effects_table: %s" % e, file=sys.stderr)
            return 1
    if args.json:
        print(json.dumps({"width": args.width, "height": args.height, "poses": args.poses,
                          "cameras": args.cameras, "rows": results}, indent=2))
    else:
        print(table(args, results))
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
