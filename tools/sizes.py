"""The largest files, classes and functions of fem_lb, forms and meshes (by lines).

Usage: ``python tools/sizes.py [ROOT]`` (default: this checkout). Classes also show how many
instance attributes they assign (``self.x = ...``).
"""

from __future__ import annotations

import ast
import sys
from pathlib import Path


def main(root: Path) -> None:
    files, classes, funcs = [], [], []
    paths = [*root.glob("fem_lb/**/*.py"), *root.glob("forms/*.py"), *root.glob("meshes/*.py")]
    for p in sorted(paths):
        src = p.read_text()
        rel = p.relative_to(root)
        files.append((src.count("\n"), str(rel)))
        for node in ast.walk(ast.parse(src)):
            size = getattr(node, "end_lineno", 0) - getattr(node, "lineno", 0) + 1
            if isinstance(node, ast.ClassDef):
                attrs = {
                    s.attr
                    for s in ast.walk(node)
                    if isinstance(s, ast.Attribute)
                    and isinstance(s.value, ast.Name)
                    and s.value.id == "self"
                    and isinstance(s.ctx, ast.Store)
                }
                classes.append((size, f"{rel}:{node.name}", len(attrs)))
            elif isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef):
                funcs.append((size, f"{rel}:{node.name}"))
    for rows, name in ((files, "files"), (classes, "classes"), (funcs, "functions")):
        rows.sort(reverse=True)
        print(name)
        for row in rows[:6]:
            print("  ", *row)
    print("files over 1000 lines:", [f for f in files if f[0] > 1000])
    print("classes over 500 lines:", [c for c in classes if c[0] > 500])


if __name__ == "__main__":
    main(Path(sys.argv[1]) if len(sys.argv) > 1 else Path(__file__).resolve().parents[1])
