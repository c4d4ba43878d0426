"""What the HTML reports of this package share: their style sheet and their command line
(`python3 -m handscan.<name>_report ARG [--json]`)."""

import json
import sys
import time

CSS = """
body { font: 15px/1.45 -apple-system, "Segoe UI", "DejaVu Sans", sans-serif; color: #222;
       max-width: 1180px; margin: 2em auto; padding: 0 1.2em; }
h1 { font-size: 1.6em; margin-bottom: 0.2em; } h2 { font-size: 1.25em; margin-top: 1.8em;
     border-bottom: 1px solid #ddd; padding-bottom: 0.2em; }
table { border-collapse: collapse; margin: 0.6em 0 1em; font-size: 0.93em; }
th, td { border: 1px solid #d4d4d4; padding: 0.25em 0.6em; text-align: right; }
th { background: #f1f3f5; } td.l, th.l { text-align: left; }
tr.total td { font-weight: 600; background: #fafafa; }
tr.bad td { background: #fdecea; } tr.warn td { background: #fff8e1; }
figure { margin: 1.2em 0 2em; } figure img { max-width: 100%; border: 1px solid #e2e2e2; }
figcaption { font-size: 0.92em; color: #444; margin-top: 0.4em; }
.note { background: #f7f7ef; border-left: 4px solid #c9b458; padding: 0.6em 1em; }
.muted { color: #777; } code { font-size: 0.92em; }
"""


def write_figures_and_page(figures, page, html, log, timed=False):
    """Draws each (path, draw) of figures with draw(path), then writes html(figure paths) to
    the page at `page` (UTF-8); logs "wrote PATH" for each, with the seconds a figure took when
    timed. Returns (page, [figure paths])."""
    written = []
    for out, draw in figures:
        t = time.monotonic()
        draw(out)
        log("wrote %s (%.1f s)" % (out, time.monotonic() - t) if timed else "wrote %s" % out)
        written.append(out)
    with open(page, "w", encoding="utf-8") as f:
        f.write(html(written))
    log("wrote %s" % page)
    return page, written


def report_main(argv, prog, description, arg, arg_help, write_report, input_errors):
    """Parses `ARG [--json]`, runs write_report(ARG) -> (report, figures) and prints them, or
    with --json only {"report": PATH, "figures": [PATHS]}. Bad input (input_errors) and
    unwritable output are one line on stderr and exit status 1."""
    import argparse
    p = argparse.ArgumentParser(prog="python3 -m " + prog, description=description)
    p.add_argument(arg, help=arg_help)
    p.add_argument("--json", action="store_true",
                   help='print only {"report": PATH, "figures": [PATHS]} on stdout')
    args = p.parse_args(argv)
    value = getattr(args, arg)
    try:
        report, figures = write_report(value)
    except input_errors as e:
        print("%s: %s" % (prog, e), file=sys.stderr)
        return 1
    except OSError as e:
        print("%s: %s: cannot write (%s)" % (prog, e.filename or value, e.strerror or e),
              file=sys.stderr)
        return 1
    if args.json:
        json.dump({"report": report, "figures": figures}, sys.stdout)
        print()
    else:
        print(report)
        for f in figures:
            print(f)
    return 0
