#!/usr/bin/env python3
"""ARCHITECTURE.md's code map against the tree: every source file under src/ is named in the
map (as `dir/file.rs`, or as `file.rs` in the row of its folder `dir/`; a folder's `mod.rs` by
the folder's row), and every path the map's first column names exists. Exit 1 with what is
missing or stale."""
import pathlib, re, sys

ROOT = pathlib.Path(sys.argv[1] if len(sys.argv) > 1 else ".")
SRC = ROOT / "src"
TOP_LEVEL = {"shaders/", "tests/", "deploy/", "tools/", "docs/", "python/"}


def code_map_rows(text: str):
    section = text.split("## Code map", 1)[1].split("\n## ", 1)[0]
    for line in section.split("\n"):
        if line.startswith("| ") and not line.startswith("| path") and not line.startswith("|---"):
            cells = line.split(" | ")
            yield cells[0].lstrip("| ").strip(), line


def main() -> int:
    text = (ROOT / "ARCHITECTURE.md").read_text()
    rows = list(code_map_rows(text))
    problems = []
    for path in sorted(SRC.rglob("*.rs")):
        rel = path.relative_to(SRC).as_posix()
        folder = rel.rsplit("/", 1)[0] + "/" if "/" in rel else ""
        name = rel.rsplit("/", 1)[-1]
        found = False
        for first, line in rows:
            names = re.findall(r"`([^`]+)`", first)
            if f"`{rel}`" in line and (rel in names or folder == ""):
                found = True
            if folder and folder in names and (name == "mod.rs" or f"`{name}`" in line):
                found = True
            # A file in a subfolder listed in its parent's row (`canonical/` with `front.rs`).
            if folder and "/" in folder[:-1]:
                parent = folder[:-1].rsplit("/", 1)[0] + "/"
                sub = folder[len(parent):]
                if parent in names and f"`{sub}`" in line and (name == "mod.rs" or f"`{name}`" in line):
                    found = True
        if not found:
            problems.append(f"src/{rel} is not in ARCHITECTURE.md's code map")
    for first, _ in rows:
        for named in re.findall(r"`([^`]+)`", first):
            if named in TOP_LEVEL:
                if not (ROOT / named).is_dir():
                    problems.append(f"the code map names {named}, which does not exist")
                continue
            if named.endswith(".rs") or named.endswith("/"):
                if not (SRC / named).exists():
                    problems.append(f"the code map names {named}, which is not in src/")
    for p in problems:
        print(p)
    print(f"code map: {len(problems)} problem(s)")
    return 1 if problems else 0


if __name__ == "__main__":
    sys.exit(main())
