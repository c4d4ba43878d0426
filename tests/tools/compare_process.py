#!/usr/bin/python3
"""The accuracy figures of two `handscan process --json` summaries of the same clip side by
side, and their ratio: how much a calibration costs against another (docs/calibration.md).

    tests/tools/compare_process.py TRUE.json ESTIMATED.json
"""
import json
import sys

FIGURES = [
    ("marker RMS (mm)", ("truth", "marker_rms_mm")),
    ("marker max (mm)", ("truth", "marker_max_mm")),
    ("segment rotation median (deg)", ("truth", "rotation_median_deg")),
    ("segment translation median (mm)", ("truth", "translation_median_mm")),
    ("labels correct", ("truth", "labels_correct")),
    ("markers reconstructed", ("truth", "seen_by_2_reconstructed")),
    ("valid segments", ("truth", "valid_segments")),
    ("one-shot depth RMS (mm)", ("oneshot", "truth", "depth_rms_mm")),
    ("lit, visible pixels decoded", ("oneshot", "truth", "lit_visible_decoded")),
    ("decoded > 2 mm off the surface", ("oneshot", "truth", "decoded_off_surface_2mm")),
]


def get(doc, path, name):
    for key in path:
        if not isinstance(doc, dict) or key not in doc:
            raise KeyError("%s: %s missing" % (name, ".".join(path)))
        doc = doc[key]
    return doc


def main(argv):
    if len(argv) != 3:
        print(__doc__.strip(), file=sys.stderr)
        return 2
    docs = []
    for path in argv[1:]:
        with open(path) as f:
            docs.append(json.load(f))
    print("%-34s %12s %12s %8s" % ("figure", "first", "second", "ratio"))
    for label, path in FIGURES:
        try:
            a, b = (get(d, path, n) for d, n in zip(docs, argv[1:]))
        except KeyError as e:
            print("%-34s %s" % (label, e))
            continue
        ratio = b / a if a else float("nan")
        print("%-34s %12.5g %12.5g %8.3f" % (label, a, b, ratio))
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv))
