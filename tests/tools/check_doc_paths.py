#!/usr/bin/env python3
"""Every path that a document of the tree names exists (ctest doc_paths).

Reads each Markdown file given (relative to SOURCE_DIR) and checks two kinds of paths:
  * the first word of each line of its code blocks that looks like a path of the tree
    (`core/`, `processing/oneshot/pattern/`, `tests/unit/{core,store}`: braces expanded);
  * every `backticked` word that starts with a top-level folder of the tree and has a slash.
Paths under build*/ (build output) and words with placeholders (<...>, *, $) are not checked.
Prints each missing path as FILE:LINE and exits 1 when there is one.

  check_doc_paths.py SOURCE_DIR DOC.md...
"""
import itertools
import os
import re
import sys


def expand(word):
    m = re.search(r"\{([^{}]*)\}", word)
    if not m:
        return [word]
    head, tail = word[:m.start()], word[m.end():]
    return list(itertools.chain.from_iterable(
        expand(head + part + tail) for part in m.group(1).split(",")))


def main():
    if len(sys.argv) < 3:
        sys.exit(__doc__.strip())
    root = sys.argv[1]
    tops = {d for d in os.listdir(root)
            if os.path.isdir(os.path.join(root, d)) and not d.startswith((".", "build"))}
    missing = 0
    checked = 0
    for doc in sys.argv[2:]:
        in_code = False
        with open(os.path.join(root, doc), encoding="utf-8") as f:
            for n, line in enumerate(f, 1):
                if line.startswith("```"):
                    in_code = not in_code
                    continue
                words = []
                if in_code:
                    first = line.split()[0] if line.strip() else ""
                    if "/" in first and first.split("/")[0] in tops:
                        words.append(first)
                else:
                    words += [w for w in re.findall(r"`([^`\s]+)`", line)
                              if "/" in w and w.split("/")[0] in tops]
                for word in words:
                    if re.search(r"[<>*$]|\.\.\.", word):
                        continue
                    for path in expand(word.rstrip(".,;:)")):
                        checked += 1
                        path = path.split(":")[0]  # file:line
                        if not os.path.exists(os.path.join(root, path)):
                            print(f"{doc}:{n}: {path} does not exist")
                            missing += 1
    print(f"check_doc_paths: {checked} paths, {missing} missing", file=sys.stderr)
    return 1 if missing else 0


if __name__ == "__main__":
    sys.exit(main())
