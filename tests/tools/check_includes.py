#!/usr/bin/env python3
"""The dependency rule of docs/architecture.md, checked on every #include of the tree.

The table between the `include-rules` markers of docs/architecture.md lists each folder of
C++ sources, the folders whose headers it may include (its own always), and the outside
libraries whose headers it must not include. A file belongs to the longest folder of the table
that contains it; an #include "x/y.h" that names a file of the tree belongs to that file's
folder. Prints every include that breaks the table as FILE:LINE and exits 1; exits 2 when the
table itself is wrong (a folder of sources with no row, a row naming a folder that does not
exist).

  check_includes.py [SOURCE_DIR]        (default: the checkout this script is in)
"""
import os
import re
import sys

BEGIN = "<!-- include-rules: begin -->"
END = "<!-- include-rules: end -->"
SOURCES = (".h", ".hpp", ".cpp", ".cc")
# Folders that are not part of the layered tree: tests include whatever they test; build output
# and the fetched or generated files are not ours.
SKIP = ("tests", "build", ".git", ".ci", "clients/python", "docs", "deploy", "systemd", "cmake")
INCLUDE = re.compile(r'^\s*#\s*include\s*([<"])([^>"]+)[>"]')


def read_table(root):
    path = os.path.join(root, "docs", "architecture.md")
    text = open(path, encoding="utf-8").read()
    if BEGIN not in text or END not in text:
        sys.exit(f"check_includes: {path} has no {BEGIN} ... {END} table")
    rows = {}
    body = text.split(BEGIN, 1)[1].split(END, 1)[0]
    for line in body.splitlines():
        cells = [c.strip() for c in line.strip().strip("|").split("|")]
        if len(cells) != 3 or not cells[0].startswith("`"):
            continue
        folder = cells[0].strip("`")
        may = [c.strip().strip("`") for c in cells[1].split(",") if c.strip().strip("`-— ")]
        never = [c.strip().strip("`") for c in cells[2].split(",") if c.strip().strip("`-— ")]
        rows[folder] = (set(may), never)
    return rows


def folder_of(path, rows):
    best = None
    for f in rows:
        if (path == f or path.startswith(f + "/")) and (best is None or len(f) > len(best)):
            best = f
    return best


def main():
    root = os.path.abspath(sys.argv[1] if len(sys.argv) > 1 else
                           os.path.join(os.path.dirname(__file__), "..", ".."))
    rows = read_table(root)
    wrong = 0
    for f, (may, _) in rows.items():
        if not os.path.isdir(os.path.join(root, f)):
            print(f"docs/architecture.md: the row `{f}` names no folder of the tree")
            wrong = 2
        for m in may:
            if m not in rows:
                print(f"docs/architecture.md: `{f}` may include `{m}`, which has no row")
                wrong = 2
    broken = 0
    checked = 0
    for dirpath, dirnames, filenames in os.walk(root):
        rel_dir = os.path.relpath(dirpath, root).replace(os.sep, "/")
        rel_dir = "" if rel_dir == "." else rel_dir
        dirnames[:] = sorted(d for d in dirnames if not any(
            (rel_dir + "/" + d).lstrip("/") == s or (rel_dir + "/" + d).lstrip("/").startswith(s + "/")
            or d.startswith("build") for s in SKIP))
        for name in sorted(filenames):
            if not name.endswith(SOURCES):
                continue
            rel = (rel_dir + "/" + name).lstrip("/")
            own = folder_of(rel, rows)
            if own is None:
                print(f"{rel}: its folder has no row in docs/architecture.md's include rules")
                wrong = 2
                continue
            may, never = rows[own]
            with open(os.path.join(root, rel), encoding="utf-8", errors="replace") as src:
                for n, line in enumerate(src, 1):
                    m = INCLUDE.match(line)
                    if not m:
                        continue
                    checked += 1
                    kind, inc = m.groups()
                    if kind == "<":
                        for lib in never:
                            if inc == lib or inc.startswith(lib.rstrip("/") + "/"):
                                print(f"{rel}:{n}: #include <{inc}>: `{own}` must not use {lib}")
                                broken += 1
                        continue
                    if not os.path.exists(os.path.join(root, inc)):
                        continue  # generated (proto/gen) or relative to the file
                    target = folder_of(inc, rows)
                    if target is None or target == own or target in may:
                        continue
                    print(f"{rel}:{n}: #include \"{inc}\": `{own}` may not include `{target}`")
                    broken += 1
    if wrong:
        return wrong
    print(f"check_includes: {checked} includes, {broken} against the rules of docs/architecture.md",
          file=sys.stderr)
    return 1 if broken else 0


if __name__ == "__main__":
    sys.exit(main())
