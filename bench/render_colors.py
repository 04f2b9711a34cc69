#!/usr/bin/env python3
"""Renders coloured meshes (the PREFIX.source.ply / PREFIX.target.ply that `gfm-match --colors`
writes) side by side into one PNG, so that a map can be looked at without a mesh viewer.

    bench/render_colors.py OUT.png MESH.ply [MESH.ply ...] [--azimuth DEG[,DEG...]]
                           [--elevation DEG] [--up=[-]x|y|z] [--height PX] [--columns N]

Every mesh is centred, turned so that --up points up the image, rotated by its --azimuth
about that axis (one angle for all, or one per mesh: shapes that face different ways) and
--elevation towards the viewer, scaled to the panel height (--columns N: N panels a row), and drawn with an
orthographic camera, a z-buffer, per-vertex colours interpolated over each triangle and
Lambert shading of the face normal. A negative axis or angle needs the "=" form
(--up=-y, --azimuth=-90,90). Needs numpy (bench/setup_venv.sh makes a venv that has it); the
PNG is written with zlib.
"""
import argparse
import os
import struct
import sys
import zlib

import numpy as np


def read_ply(path):
    """ASCII PLY: x y z red green blue per vertex (other properties are skipped) and a face
    element with a vertex_indices list; polygons are fanned into triangles."""
    with open(path) as f:
        lines = f.read().split("\n")
    if not lines or lines[0].strip() != "ply":
        raise SystemExit(f"{path}: not a PLY file")
    elements = []  # [name, count, [(property name, is list)]] in file order
    i = 1
    while i < len(lines) and lines[i].strip() != "end_header":
        w = lines[i].split()
        i += 1
        if not w or w[0] in ("comment", "obj_info"):
            continue
        if w[0] == "format" and w[1] != "ascii":
            raise SystemExit(f"{path}: {w[1]} PLY is not read here (gfm-match --colors writes ASCII)")
        if w[0] == "element":
            elements.append([w[1], int(w[2]), []])
        elif w[0] == "property" and elements:
            elements[-1][2].append((w[-1], w[1] == "list"))
    if i == len(lines):
        raise SystemExit(f"{path}: no end_header")
    body = iter(lines[i + 1:])
    V = C = None
    F = []
    need = ["x", "y", "z", "red", "green", "blue"]
    for name, count, props in elements:
        rows = [next(body).split() for _ in range(count)]
        if name == "vertex":
            if any(p[1] for p in props):
                raise SystemExit(f"{path}: list properties on vertices are not read here")
            names = [p[0] for p in props]
            if any(p not in names for p in need):
                raise SystemExit(f"{path}: needs vertex properties {' '.join(need)} (has {' '.join(names)})")
            vert = np.array(rows, dtype=float).reshape(count, len(names))
            cols = [names.index(p) for p in need]
            V, C = vert[:, cols[:3]], vert[:, cols[3:]] / 255.0
        elif name == "face":
            for w in rows:
                at, idx = 0, None
                for pname, is_list in props:  # walk the properties to the index list
                    n = int(w[at]) if is_list else 0
                    if pname in ("vertex_indices", "vertex_index"):
                        idx = [int(x) for x in w[at + 1:at + 1 + n]]
                    at += 1 + n
                if idx is None:
                    raise SystemExit(f"{path}: faces have no vertex_indices")
                F += [[idx[0], idx[j], idx[j + 1]] for j in range(1, len(idx) - 1)]
    if V is None or not F:
        raise SystemExit(f"{path}: needs vertices and faces")
    return V, C, np.array(F, dtype=np.int64)


def rotation(up, azimuth, elevation):
    """Rows map mesh coordinates to (right, up, towards the viewer)."""
    axes = {"x": [[0, 0, 1], [1, 0, 0], [0, 1, 0]], "y": np.eye(3), "z": [[1, 0, 0], [0, 0, 1], [0, -1, 0]]}
    R0 = np.array(axes[up.lstrip("-")], dtype=float)
    if up.startswith("-"):
        R0 = np.diag([1.0, -1.0, -1.0]) @ R0  # half a turn about the image's horizontal axis
    a, e = np.radians(azimuth), np.radians(elevation)
    Ry = np.array([[np.cos(a), 0, np.sin(a)], [0, 1, 0], [-np.sin(a), 0, np.cos(a)]])
    Rx = np.array([[1, 0, 0], [0, np.cos(e), -np.sin(e)], [0, np.sin(e), np.cos(e)]])
    return Rx @ Ry @ R0


def render(V, C, F, R, height):
    P = (V - V.mean(0)) @ R.T
    lo, hi = P.min(0), P.max(0)
    margin = 0.05 * height
    scale = (height - 2 * margin) / max(hi[1] - lo[1], 1e-12)
    w = int(np.ceil((hi[0] - lo[0]) * scale + 2 * margin))
    X = (P[:, 0] - lo[0]) * scale + margin + (w - 2 * margin - (hi[0] - lo[0]) * scale) / 2
    Y = (hi[1] - P[:, 1]) * scale + margin
    Z = P[:, 2]
    img = np.ones((height, w, 3))
    depth = np.full((height, w), -np.inf)
    n = np.cross(P[F[:, 1]] - P[F[:, 0]], P[F[:, 2]] - P[F[:, 0]])
    n /= np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-300)
    shade = 0.25 + 0.75 * np.abs(n[:, 2])
    for t in range(len(F)):
        a, b, c = F[t]
        xs, ys = np.array([X[a], X[b], X[c]]), np.array([Y[a], Y[b], Y[c]])
        x0, x1 = max(int(np.floor(xs.min())), 0), min(int(np.ceil(xs.max())), w - 1)
        y0, y1 = max(int(np.floor(ys.min())), 0), min(int(np.ceil(ys.max())), height - 1)
        if x1 < x0 or y1 < y0:
            continue
        gx, gy = np.meshgrid(np.arange(x0, x1 + 1) + 0.5, np.arange(y0, y1 + 1) + 0.5)
        d = (ys[1] - ys[2]) * (xs[0] - xs[2]) + (xs[2] - xs[1]) * (ys[0] - ys[2])
        if abs(d) < 1e-12:
            continue
        l0 = ((ys[1] - ys[2]) * (gx - xs[2]) + (xs[2] - xs[1]) * (gy - ys[2])) / d
        l1 = ((ys[2] - ys[0]) * (gx - xs[2]) + (xs[0] - xs[2]) * (gy - ys[2])) / d
        l2 = 1 - l0 - l1
        inside = (l0 >= -1e-9) & (l1 >= -1e-9) & (l2 >= -1e-9)
        if not inside.any():
            continue
        z = l0 * Z[a] + l1 * Z[b] + l2 * Z[c]
        sub = depth[y0:y1 + 1, x0:x1 + 1]
        win = inside & (z > sub)
        if not win.any():
            continue
        sub[win] = z[win]
        col = (l0[..., None] * C[a] + l1[..., None] * C[b] + l2[..., None] * C[c]) * shade[t]
        img[y0:y1 + 1, x0:x1 + 1][win] = col[win]
    return img


def write_png(path, img):
    h, w, _ = img.shape
    raw = (np.clip(img, 0, 1) * 255 + 0.5).astype(np.uint8)
    data = b"".join(b"\x00" + raw[y].tobytes() for y in range(h))

    def chunk(kind, payload):
        return struct.pack(">I", len(payload)) + kind + payload + struct.pack(">I", zlib.crc32(kind + payload) & 0xFFFFFFFF)

    png = b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", struct.pack(">IIBBBBB", w, h, 8, 2, 0, 0, 0))
    png += chunk(b"IDAT", zlib.compress(data, 9)) + chunk(b"IEND", b"")
    tmp = path + ".tmp"
    with open(tmp, "wb") as f:
        f.write(png)
    os.replace(tmp, path)


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("out")
    ap.add_argument("meshes", nargs="+")
    ap.add_argument("--azimuth", default="0", help="degrees; one value, or one per mesh separated by commas")
    ap.add_argument("--elevation", type=float, default=0.0)
    ap.add_argument("--up", choices=["x", "y", "z", "-x", "-y", "-z"], default="y")
    ap.add_argument("--height", type=int, default=400)
    ap.add_argument("--columns", type=int, default=0, help="panels per row (default: all in one row)")
    args = ap.parse_args()
    az = [float(a) for a in args.azimuth.split(",")]
    if len(az) == 1:
        az *= len(args.meshes)
    if len(az) != len(args.meshes):
        raise SystemExit(f"--azimuth: {len(az)} angles for {len(args.meshes)} meshes")
    panels = [render(*read_ply(p), rotation(args.up, a, args.elevation), args.height) for p, a in zip(args.meshes, az)]
    cols = args.columns if args.columns > 0 else len(panels)
    # Each column as wide as its widest panel; a white gap between columns and between rows.
    widths = [max(p.shape[1] for p in panels[c::cols]) for c in range(cols)]
    gap = max(args.height // 20, 4)
    rows = []
    for r in range(0, len(panels), cols):
        row = np.ones((args.height, sum(widths) + gap * (cols - 1), 3))
        x = 0
        for c, p in enumerate(panels[r:r + cols]):
            off = x + (widths[c] - p.shape[1]) // 2
            row[:, off:off + p.shape[1]] = p
            x += widths[c] + gap
        rows += [row, np.ones((gap, row.shape[1], 3))]
    full = np.concatenate(rows[:-1], axis=0)
    write_png(args.out, full)
    print(f"wrote {args.out}")


if __name__ == "__main__":
    sys.exit(main())
