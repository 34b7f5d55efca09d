"""List the functions longer than N lines (``def`` line to last line, docstring included).

    python tools/long_functions.py [FOLDER] [N]      # defaults: jaxdelay 40

Nested functions and methods are listed by their dotted name (``Class.method``, ``outer.inner``).
"""
from __future__ import annotations

import ast
import sys
from pathlib import Path


def long_functions(root: Path, limit: int) -> list[tuple[int, str, str]]:
    """(lines, file:line, name) of every function in ``root``'s .py files longer than ``limit``."""
    rows = []

    def walk(node, path, prefix):
        for ch in ast.iter_child_nodes(node):
            if isinstance(ch, (ast.FunctionDef, ast.AsyncFunctionDef)):
                n = ch.end_lineno - ch.lineno + 1
                if n > limit:
                    rows.append((n, f"{path}:{ch.lineno}", prefix + ch.name))
                walk(ch, path, prefix + ch.name + ".")
            elif isinstance(ch, ast.ClassDef):
                walk(ch, path, prefix + ch.name + ".")
            else:
                walk(ch, path, prefix)

    for f in sorted(root.rglob("*.py")):
        walk(ast.parse(f.read_text()), f, "")
    return rows


if __name__ == "__main__":
    root = Path(sys.argv[1] if len(sys.argv) > 1 else "jaxdelay")
    limit = int(sys.argv[2]) if len(sys.argv) > 2 else 40
    rows = long_functions(root, limit)
    for n, where, name in rows:
        print(f"{n:4d}  {where}  {name}")
    print(f"{len(rows)} functions longer than {limit} lines")
