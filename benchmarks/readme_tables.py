"""Put the tables of the last benchmark and demo runs into the README, so that they cannot drift from them.

A README block between ``<!-- generated: FILE -->`` and ``<!-- end generated -->`` holds the first markdown
table of FILE (a path relative to the repository root, e.g. ``results/paper/table.md``, which ``make demo``
writes). Hand edits of such a block are overwritten: change the script that writes FILE instead.

Usage::

    python benchmarks/readme_tables.py            # rewrite the blocks whose file exists
    python benchmarks/readme_tables.py --check    # exit 1 if a block differs from its file
"""

from __future__ import annotations

import argparse
import re
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
BLOCK = re.compile(r"(<!-- generated: (?P<file>\S+) -->\n)(?P<body>.*?)(<!-- end generated -->)", re.DOTALL)


def first_table(markdown: str) -> str:
    """The first run of lines that start with ``|`` (a markdown table), with its final newline."""
    lines, table = markdown.splitlines(), []
    for line in lines:
        if line.startswith("|"):
            table.append(line)
        elif table:
            break
    if not table:
        raise ValueError("no markdown table")
    return "\n".join(table) + "\n"


def splice(readme: str, root: Path) -> tuple[str, list[str], list[str]]:
    """The README with every block whose file exists replaced; the files used and the files missing."""
    used, missing = [], []

    def replace(m):
        path = root / m["file"]
        if not path.is_file():
            missing.append(m["file"])
            return m[0]
        used.append(m["file"])
        return m[1] + first_table(path.read_text(encoding="utf-8")) + m[4]

    return BLOCK.sub(replace, readme), used, missing


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--check", action="store_true", help="change nothing: exit 1 if a block differs from its file")
    p.add_argument("--readme", default=str(ROOT / "README.md"), help="the README to update")
    args = p.parse_args(argv)
    readme = Path(args.readme)
    text = readme.read_text(encoding="utf-8")
    new, used, missing = splice(text, ROOT)
    for name in missing:
        print(f"not found (run the script that writes it first): {name}")
    if args.check:
        print("README tables match their files" if new == text else "README tables differ from their files")
        return int(new != text)
    if new != text:
        readme.write_text(new, encoding="utf-8")
    print(f"{readme}: {len(used)} table(s) from {', '.join(used) or 'no file'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
