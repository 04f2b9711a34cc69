#!/usr/bin/env python3
"""Matches two meshes with gfm's automatic pipeline (or a trained model) and writes the point map.

    match_two_meshes.py SOURCE TARGET OUT.map [--model model.gfm]
                        [--source-vts A.vts --target-vts B.vts]

OUT.map gets one line per source vertex: the 0-based index of its target vertex, as
gfm-match writes it. With ground truth (.vts files, FAUST_r's 1-based format) the mean
geodesic error is printed, x100 as in the papers' tables. Needs `import gfm`
(docs/python.md: PYTHONPATH=build/python after a build with -DGFM_PYTHON=ON, or pip install .).
"""

import argparse
import sys
import time

import gfm


def main():
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("source")
    p.add_argument("target")
    p.add_argument("output", help="point map to write (line i: the target vertex of source vertex i)")
    p.add_argument("--model", help="trained model (gfm-train's model.gfm)")
    p.add_argument("--source-vts", help="ground truth on the source (.vts)")
    p.add_argument("--target-vts", help="ground truth on the target (.vts)")
    args = p.parse_args()
    if (args.source_vts is None) != (args.target_vts is None):
        p.error("give both --source-vts and --target-vts, or neither")

    t0 = time.monotonic()
    try:
        source = gfm.Shape(args.source)  # the unit-area mesh and 100 eigenpairs, cached
        target = gfm.Shape(args.target)
        result = gfm.match(source, target, model=args.model)
        gfm.write_map(args.output, result.T12)
        print(f"{source.name} ({source.num_vertices} vertices) -> {target.name} ({target.num_vertices} vertices): "
              f"wrote {args.output} in {time.monotonic() - t0:.1f} s")
        if args.source_vts:
            vts1 = gfm.read_vts(args.source_vts, source.num_vertices)
            vts2 = gfm.read_vts(args.target_vts, target.num_vertices)
            errors = gfm.geodesic_error(result.T12, target, vts1, vts2)
            print(f"mean geodesic error x100: {100 * errors.mean:.2f} over {len(errors.errors)} points")
    except (ValueError, ArithmeticError) as e:  # gfm.InputError, gfm.NumericalError
        print(f"match_two_meshes: {e}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
