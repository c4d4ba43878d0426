#!/usr/bin/python3
"""What each of the simulator's effects costs the pipeline (docs/sim.md, "What each effect costs").

Renders one clip per row with `handscan sim generate` (the `ideal` preset, the `realistic` one,
and `ideal` with one physical model on), runs `handscan process --json` on it against its
truth, and prints one row per clip: the marker stage (RMS, labels correct, segments' median
rotation and translation error) and the one-shot scan (depth RMS, share of the lit and visible
pixels decoded, share of the decoded more than 2 mm off the surface), with the rendering time
per frame.

  effects_table.py --handscan build/clients/handscan/handscan --out DIR
                   [--width 1600] [--height 1200] [--poses 3] [--cameras 39]
                   [--rows ideal,realistic,lens,...] [--json]

Progress goes to stderr; stdout holds the table (Markdown), or with --json one JSON document.
Each clip and its processed folder stay under DIR (DIR/<row>, DIR/<row>.processed).
"""
import argparse
import json
import os
import subprocess
import sys
import time

MODELS = ["lens", "scatter", "sensor", "projection", "room", "motion_blur", "deformation"]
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
]


def run_json(cmd):
    r = subprocess.run(cmd, capture_output=True, text=True)
    if r.returncode != 0:
        raise RuntimeError("%s: exit %d\n%s" % (" ".join(cmd), r.returncode, r.stderr[-2000:]))
    return json.loads(r.stdout)


def row_options(row):
    if row in ("ideal", "realistic"):
        return ["--preset", row]
    return ["--preset", "ideal", "--effects", row]


def measure(args, row):
    clip = os.path.join(args.out, row)
    t0 = time.monotonic()
    gen = run_json([args.handscan, "sim", "generate", "--out", clip, "--poses", str(args.poses),
                    "--width", str(args.width), "--height", str(args.height), "--cameras",
                    str(args.cameras), "--force", "--json"] + row_options(row))
    render_s = time.monotonic() - t0
    proc = run_json([args.handscan, "process", clip, "--out", clip + ".processed", "--force",
                     "--json"])
    frames = args.poses * args.cameras
    result = {"row": row, "render_ms_per_frame": 1000 * gen.get("seconds", render_s) / frames}
    for heading, get, _ in COLUMNS:
        result[heading] = get(proc)
    return result


def table(results):
    headings = ["effects"] + [c[0] for c in COLUMNS] + ["render (ms a frame)"]
    lines = ["| " + " | ".join(headings) + " |", "|" + "---|" * len(headings)]
    for r in results:
        name = r["row"] if r["row"] in ("ideal", "realistic") else "ideal + " + r["row"]
        cells = [name]
        for heading, _, fmt in COLUMNS:
            cells.append("–" if r[heading] is None else fmt.format(r[heading]))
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
    p.add_argument("--json", action="store_true", help="one JSON document on stdout")
    args = p.parse_args(argv)
    rows = [r for r in args.rows.split(",") if r]
    unknown = [r for r in rows if r not in ROWS]
    if unknown or not rows:
        p.error("--rows: unknown row %r (one of: %s)" % (unknown[0] if unknown else "",
                                                          " ".join(ROWS)))
    for name in ("poses", "cameras", "width", "height"):
        if getattr(args, name) < 1:
            p.error("--%s: must be positive, got %d" % (name, getattr(args, name)))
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
        print(table(results))
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
