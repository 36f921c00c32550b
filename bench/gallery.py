"""The gallery's pictures (docs/gallery/README.md): Figs. 2, 4, 6, 13, 14/15, 16, the
stand-ins, and a frame strip and a GIF of any scene.

Run: ``.venv/bin/python bench/gallery.py [NAME ...]`` (names of
``fem_lb.bench.gallery.PICTURES``; default all) and/or ``--scene STEM`` (repeatable; a file
of ``scenes/``, ``--scene all`` for every one) with ``--quick`` for coarser meshes. Writes
PNGs and GIFs into docs/gallery/ (``--out DIR`` elsewhere). Renders headless (pyvista
off-screen).
"""

import argparse
import sys
from pathlib import Path

import fem_lb  # noqa: F401  (dolfinx_solver first; one BLAS thread)
from fem_lb.bench.gallery import PICTURES, SCENES_DIR, scene_pictures, write_gallery


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__)
    p.add_argument("names", nargs="*", help=f"pictures: {', '.join(PICTURES)} (default: all)")
    p.add_argument(
        "--scene",
        action="append",
        default=[],
        help="strip and GIF of scenes/STEM.toml (repeatable; 'all': every scene)",
    )
    p.add_argument("--quick", action="store_true", help="coarser meshes for --scene")
    p.add_argument("--out", default=str(Path(__file__).resolve().parents[1] / "docs" / "gallery"))
    args = p.parse_args(argv)
    files = []
    if args.names or not args.scene:
        files += write_gallery(args.out, only=args.names or None)
    scenes = args.scene
    if "all" in scenes:
        scenes = sorted(q.stem for q in SCENES_DIR.glob("*.toml"))
    files += scene_pictures(args.out, scenes, quick=args.quick)
    for path in files:
        print(path)
    return 0


if __name__ == "__main__":
    sys.exit(main())
