#!/usr/bin/env python3
"""Fails when the top-level modules of a crate import each other in a circle.

A module's imports are the `crate::name` paths in its code (a `use crate::{a, b}` group
included; comments and doc links are not code). One module per top-level `mod` of the crate
root: `src/name.rs` or `src/name/` with everything below it. Prints each cycle found, one per
strongly connected group, and exits 1 when there is any.

    scripts/module-cycles.py [CRATE ...]    (core, sim, net, hw, trepan; all when none named)
"""
import re
import sys
from pathlib import Path

CRATES = {"core": "core/src/lib.rs", "sim": "sim/src/lib.rs", "net": "net/src/lib.rs",
          "hw": "hw/src/lib.rs", "trepan": "src/main.rs"}


def code(text):
    """The text without comments, string literals and its unit tests (a `#[cfg(test)]` module
    at the end of the file: tests may use whatever they test with)."""
    text = text.split("#[cfg(test)]\nmod tests", 1)[0]
    text = re.sub(r'"(?:\\.|[^"\\])*"', '""', text)
    text = re.sub(r"/\*.*?\*/", "", text, flags=re.S)
    return "\n".join(line.split("//", 1)[0] for line in text.splitlines())


def group_names(body):
    """The first names of a `{a, b::c, d::{e}}` group."""
    names, depth, current = [], 0, ""
    for ch in body:
        if ch == "{":
            depth += 1
        elif ch == "}":
            depth -= 1
        elif ch == "," and depth == 0:
            names.append(current)
            current = ""
            continue
        if depth == 0:
            current += ch
    names.append(current)
    return {n.strip().split("::")[0].strip() for n in names if n.strip()}


def imports(text):
    text = code(text)
    found = set(re.findall(r"\bcrate::([a-z_][a-z0-9_]*)", text))
    for m in re.finditer(r"\bcrate::\{", text):
        depth, i = 1, m.end()
        while depth and i < len(text):
            depth += {"{": 1, "}": -1}.get(text[i], 0)
            i += 1
        found |= group_names(text[m.end():i - 1])
    return found


def modules(root):
    src = root.parent
    names = re.findall(r"^\s*(?:pub(?:\([^)]*\))?\s+)?mod\s+([a-z_][a-z0-9_]*)\s*;", root.read_text(), re.M)
    result = {}
    for name in names:
        files = [src / f"{name}.rs"] if (src / f"{name}.rs").exists() else []
        if (src / name).is_dir():
            files += sorted((src / name).rglob("*.rs"))
        result[name] = files
    return result


def cycles(graph):
    """Strongly connected groups of more than one module (Tarjan)."""
    index, low, stack, on, out, counter = {}, {}, [], set(), [], [0]

    def visit(v):
        index[v] = low[v] = counter[0]
        counter[0] += 1
        stack.append(v)
        on.add(v)
        for w in sorted(graph[v]):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            group = []
            while True:
                w = stack.pop()
                on.discard(w)
                group.append(w)
                if w == v:
                    break
            if len(group) > 1:
                out.append(sorted(group))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return out


def main():
    repo = Path(__file__).resolve().parent.parent
    named = sys.argv[1:] or list(CRATES)
    unknown = [c for c in named if c not in CRATES]
    if unknown:
        print(f"unknown crate {', '.join(unknown)}; the crates are {', '.join(CRATES)}")
        return 2
    failed = False
    for crate in named:
        root = CRATES[crate]
        mods = modules(repo / root)
        graph = {}
        for name, files in mods.items():
            used = set()
            for f in files:
                if f.name != "tests.rs":  # a `#[cfg(test)] mod tests;` file
                    used |= imports(f.read_text())
            graph[name] = {u for u in used if u in mods and u != name}
        for group in cycles(graph):
            failed = True
            edges = [f"{a} -> {b}" for a in group for b in sorted(graph[a]) if b in group]
            print(f"{crate}: modules in a cycle: {', '.join(group)} ({'; '.join(edges)})")
    if not failed:
        print("no import cycle among the modules of " + ", ".join(named))
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
