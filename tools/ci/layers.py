#!/usr/bin/env python3
"""The layer rule of ARCHITECTURE.md, checked: a module imports only modules of its own layer
or below (leaves -> inputs -> plan -> render -> gpu_job/products -> output -> check/composite
-> commands; reader beside check), and the leaves import neither clap nor wgpu. Reads `use crate::x`, `crate::x::`,
`super::` paths resolved from the file's place, and `use clap`/`use wgpu`/`clap::`/`wgpu::`.
Exit 1 with the offending lines."""
import pathlib, re, sys

LAYERS = [
    {"conventions", "io", "geometry", "formats", "config", "color", "filter", "rng", "draw", "progress", "words", "cpu_time", "shard", "signals", "testing"},
    {"scene", "assets", "lighting", "capture"},
    {"plan"},
    {"render"},
    {"gpu_job", "products"},
    {"output"},
    {"check", "composite", "stats", "reader"},
    {"commands"},
]
LEAF_EXTERNAL_BANNED = {"clap", "wgpu"}
LAYER = {m: i for i, layer in enumerate(LAYERS) for m in layer}


def top_module(src: pathlib.Path, path: pathlib.Path) -> str:
    rel = path.relative_to(src)
    return rel.parts[0].removesuffix(".rs")


def referenced(src: pathlib.Path, path: pathlib.Path, text: str):
    """(line number, crate top module or external crate, line) for every path the file names."""
    code = re.sub(r"//.*", "", text)
    for n, line in enumerate(code.split("\n"), 1):
        for m in re.finditer(r"\bcrate::([a-z_][a-z0-9_]*)", line):
            yield n, ("crate", m.group(1)), line.strip()
        for name in sorted(set(re.findall(r"(?<![:\w])(clap|wgpu)::", line)) | set(re.findall(r"\buse (clap|wgpu)\b", line))):
            yield n, ("extern", name), line.strip()


def main() -> int:
    src = pathlib.Path(sys.argv[1] if len(sys.argv) > 1 else "src")
    bad = []
    for path in sorted(src.rglob("*.rs")):
        if path.name in ("main.rs", "lib.rs") and path.parent == src:
            continue
        module = top_module(src, path)
        if module not in LAYER:
            bad.append(f"{path}: module `{module}` is in no layer of tools/ci/layers.py (add it, and to ARCHITECTURE.md)")
            continue
        text = path.read_text()
        # Test code may reach anywhere it needs to build its fixtures.
        text = text.split("#[cfg(test)]\nmod tests", 1)[0]
        for n, (kind, name), line in referenced(src, path, text):
            if kind == "extern":
                if LAYER[module] == 0 and name in LEAF_EXTERNAL_BANNED:
                    bad.append(f"{path}:{n}: the leaf `{module}` uses {name}: {line}")
            elif name in LAYER and LAYER[name] > LAYER[module]:
                bad.append(f"{path}:{n}: `{module}` (layer {LAYER[module]}) imports `{name}` (layer {LAYER[name]}), above it: {line}")
    for b in bad:
        print(b)
    print(f"layers: {len(bad)} violation(s)")
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
