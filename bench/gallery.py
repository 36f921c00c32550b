"""The gallery's pictures (docs/gallery/README.md): Figs. 4, 6, 13, 14/15 and the stand-ins.

Run: ``.venv/bin/python bench/gallery.py [NAME ...]`` (names of
``fem_lb.bench.gallery.PICTURES``; default all). Writes PNGs and GIFs into docs/gallery/
(``--out DIR`` elsewhere). Renders headless (pyvista off-screen).
"""

import argparse
import sys
from pathlib import Path

import fem_lb  # noqa: F401  (dolfinx_solver first; one BLAS thread)
from fem_lb.bench.gallery import PICTURES, write_gallery


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__)
    p.add_argument("names", nargs="*", help=f"pictures: {', '.join(PICTURES)} (default: all)")
    p.add_argument("--out", default=str(Path(__file__).resolve().parents[1] / "docs" / "gallery"))
    args = p.parse_args(argv)
    for path in write_gallery(args.out, only=args.names or None):
        print(path)
    return 0


if __name__ == "__main__":
    sys.exit(main())
