"""Put the tables of the last demo and benchmark runs into the README and docs/, so that they cannot drift.

A block of README.md or of any ``docs/*.md`` between ``<!-- generated: FILE [options] -->`` and
``<!-- end generated -->`` holds a markdown table of FILE (a path relative to the repository root, e.g.
``results/paper/table.md``, which ``make demo`` writes). The options pick a part of it:

* ``table=N``: the N-th table of FILE (default 1, the first);
* ``columns=1,2,5``: these columns only (1-based, in this order);
* ``rows=1,4``: these body rows only (1-based, after the header and its rule).

Hand edits of a block are overwritten: change the script that writes FILE instead.

``--check`` changes nothing. It exits 1 when a block differs from a fresh run of its file, when FILE is
missing, or when FILE is older than the code that writes it (``lfdpso_pin/``, ``demos/``, ``urdf/``):
a check against a stale ``results/`` would compare the committed table with an old run, not with what
the committed code prints. Timing columns (a header ending in ``[s]``) are left out of the comparison:
they are measurements of one machine at one moment, not outputs of the code.

Usage::

    make demo && python benchmarks/readme_tables.py            # rewrite the blocks from the new files
    make demo && python benchmarks/readme_tables.py --check    # exit 1 if a block differs (CI runs this)
"""

from __future__ import annotations

import argparse
import re
import sys
from dataclasses import dataclass
from pathlib import Path

from lfdpso_pin._base.io import write_text

ROOT = Path(__file__).resolve().parent.parent
BLOCK = re.compile(
    r"(?P<open><!-- generated: (?P<file>\S+)(?P<options>(?: \w+=\S+)*) -->\n)"
    r"(?P<body>.*?)(?P<close><!-- end generated -->)",
    re.DOTALL,
)
#: The code whose output the generated files are: a file older than any of these is stale.
SOURCES = ("lfdpso_pin/**/*.py", "demos/*.py", "urdf/*.urdf")


def documents(root: Path = ROOT) -> list[Path]:
    """The markdown files that may hold generated blocks: README.md, then docs/*.md in name order."""
    return [root / "README.md", *sorted((root / "docs").glob("*.md"))]


def tables(markdown: str) -> list[list[str]]:
    """Every markdown table of a text: runs of lines that start with ``|``, each a list of its lines."""
    found, table = [], []
    for line in [*markdown.splitlines(), ""]:
        if line.startswith("|"):
            table.append(line)
        elif table:
            found.append(table)
            table = []
    return found


def cells(line: str) -> list[str]:
    """The cells of one table line, stripped (``| a | b |`` -> ``["a", "b"]``)."""
    return [c.strip() for c in line.strip().strip("|").split("|")]


def _indices(value: str, what: str, n: int) -> list[int]:
    try:
        picked = [int(v) for v in value.split(",")]
    except ValueError:
        raise ValueError(f"{what}={value}: expected 1-based numbers separated by commas") from None
    bad = [i for i in picked if not 1 <= i <= n]
    if bad:
        raise ValueError(f"{what}={value}: {bad} not in 1..{n}")
    return [i - 1 for i in picked]


def select(markdown: str, options: str = "") -> str:
    """The table of ``markdown`` that ``options`` (``table=N columns=... rows=...``) pick, with its final newline."""
    opts = dict(o.split("=", 1) for o in options.split())
    unknown = set(opts) - {"table", "columns", "rows"}
    if unknown:
        raise ValueError(f"unknown option(s) {sorted(unknown)}: expected table=, columns=, rows=")
    found = tables(markdown)
    if not found:
        raise ValueError("no markdown table")
    (k,) = _indices(opts.get("table", "1"), "table", len(found))
    head, rule, *body = found[k]
    if "rows" in opts:
        body = [body[i] for i in _indices(opts["rows"], "rows", len(body))]
    lines = [head, rule, *body]
    if "columns" in opts:
        keep = _indices(opts["columns"], "columns", len(cells(head)))
        lines = ["| " + " | ".join(cells(line)[i] for i in keep) + " |" for line in (head, *body)]
        lines.insert(1, "|" + "---|" * len(keep))
    return "\n".join(lines) + "\n"


@dataclass
class Block:
    """One generated block of a document: its file, options, committed body and what the file gives now."""

    document: Path
    file: str
    options: str
    body: str
    fresh: str | None  # None: the file is missing

    def differences(self) -> list[str]:
        """The cells in which ``body`` differs from ``fresh``, timing columns (``[s]``) left out."""
        if self.fresh is None:
            return [f"{self.file} not found (run the script that writes it first: make demo)"]
        old, new = tables(self.body), tables(self.fresh)
        old, new = (old[0] if old else []), new[0]
        where = f"{self.document.name}, table from {self.file}"
        if len(old) != len(new):
            return [f"{where}: {len(old) - 2} rows committed, {len(new) - 2} in the file"]
        head = cells(new[0])
        out = []
        for r, (a, b) in enumerate(zip(old, new)):
            ca, cb = cells(a), cells(b)
            if len(ca) != len(cb):
                out.append(f"{where}, line {r + 1}: {len(ca)} columns committed, {len(cb)} in the file")
                continue
            for c, (x, y) in enumerate(zip(ca, cb)):
                if x != y and not (r > 1 and head[c].endswith("[s]")):
                    row = cb[0] if r > 1 else "header"
                    out.append(f"{where}: {row!r}, {head[c]!r}: committed {x!r}, the file says {y!r}")
        return out


def blocks(text: str, document: Path, root: Path = ROOT) -> list[Block]:
    """The generated blocks of one document, each with its file's table as it is now under ``root``."""
    found = []
    for m in BLOCK.finditer(text):
        path = root / m["file"]
        fresh = select(path.read_text(encoding="utf-8"), m["options"]) if path.is_file() else None
        found.append(Block(document, m["file"], m["options"].strip(), m["body"], fresh))
    return found


def splice(text: str, root: Path = ROOT) -> tuple[str, list[str], list[str]]:
    """The document with every block whose file exists replaced; the files used and the files missing."""
    used, missing = [], []

    def replace(m):
        path = root / m["file"]
        if not path.is_file():
            missing.append(m["file"])
            return m[0]
        used.append(m["file"])
        return m["open"] + select(path.read_text(encoding="utf-8"), m["options"]) + m["close"]

    return BLOCK.sub(replace, text), used, missing


def stale(files: list[str], root: Path = ROOT) -> list[str]:
    """The files (of ``files``, under ``root``) older than the newest source that writes them."""
    sources = [p for pattern in SOURCES for p in ROOT.glob(pattern)]
    newest = max(sources, key=lambda p: p.stat().st_mtime)
    return [
        f"{f} is older than {newest.relative_to(ROOT)}: run make demo again"
        for f in sorted(set(files))
        if (root / f).is_file() and (root / f).stat().st_mtime < newest.stat().st_mtime
    ]


def check(root: Path = ROOT, docs: list[Path] | None = None) -> list[str]:
    """Every problem ``--check`` reports: blocks that differ from their files (timings aside), missing files."""
    problems = []
    for doc in documents(ROOT) if docs is None else docs:
        for block in blocks(doc.read_text(encoding="utf-8"), doc, root):
            problems += block.differences()
    return problems


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument(
        "--check", action="store_true", help="change nothing: exit 1 if a block differs from its (fresh) file"
    )
    args = p.parse_args(argv)
    docs = documents()
    if args.check:
        files = [b.file for d in docs for b in blocks(d.read_text(encoding="utf-8"), d)]
        problems = stale(files) + check(ROOT, docs)
        for line in problems:
            print(line)
        n = len(files)
        print(f"{n} generated table(s): " + ("not what a fresh run prints" if problems else "match a fresh run"))
        return int(bool(problems))
    for doc in docs:
        text = doc.read_text(encoding="utf-8")
        new, used, missing = splice(text)
        for name in missing:
            print(f"not found (run the script that writes it first): {name}")
        if new != text:
            write_text(doc, new)  # atomic: an interrupted run leaves the document whole
        if used or missing:
            print(f"{doc.relative_to(ROOT)}: {len(used)} table(s) from {', '.join(used) or 'no file'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
