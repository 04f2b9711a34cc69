#!/usr/bin/env python3
"""Training curves of gfm-train runs as one SVG: training loss (mean per epoch) and
validation error over steps, one colour per run. Standard library only.

    bench/plot_training.py OUT.svg LABEL=RUN/log.jsonl [LABEL=...]
"""
import json
import sys

COLORS = ["#1f77b4", "#d62728", "#2ca02c", "#9467bd", "#ff7f0e"]


def read(path):
    loss, val, epochs = {}, [], {}
    with open(path) as f:
        for line in f:
            try:
                r = json.loads(line)
            except ValueError:
                continue
            if "loss" in r:
                e = r["epoch"]
                epochs.setdefault(e, []).append((r["step"], r["loss"]))
            if "val_error" in r:
                val.append((r["step"], 100 * r["val_error"]))
    for e, rows in epochs.items():
        loss[rows[-1][0]] = sum(l for _, l in rows) / len(rows)
    return sorted(loss.items()), val


def panel(runs, key, x0, title, ylabel):
    w, h, pad = 420, 300, 50
    series = [(label, data[key]) for label, data in runs]
    pts = [p for _, s in series for p in s]
    if not pts:
        return ""
    xmax = max(p[0] for p in pts) or 1
    ymax = max(p[1] for p in pts) * 1.05 or 1
    out = [f'<text x="{x0 + w / 2}" y="20" text-anchor="middle" font-size="14">{title}</text>',
           f'<rect x="{x0 + pad}" y="30" width="{w - pad}" height="{h - 60}" fill="none" stroke="#444"/>',
           f'<text x="{x0 + 12}" y="{h / 2}" font-size="11" transform="rotate(-90 {x0 + 12} {h / 2})">{ylabel}</text>',
           f'<text x="{x0 + w / 2 + 20}" y="{h - 8}" font-size="11" text-anchor="middle">step (max {xmax})</text>',
           f'<text x="{x0 + pad - 4}" y="36" font-size="10" text-anchor="end">{ymax:.3g}</text>',
           f'<text x="{x0 + pad - 4}" y="{h - 30}" font-size="10" text-anchor="end">0</text>']
    for i, (label, s) in enumerate(series):
        if not s:
            continue
        c = COLORS[i % len(COLORS)]
        xy = " ".join(f"{x0 + pad + (w - pad) * x / xmax:.1f},{30 + (h - 60) * (1 - y / ymax):.1f}" for x, y in s)
        out.append(f'<polyline points="{xy}" fill="none" stroke="{c}" stroke-width="2"/>')
        out.append(f'<text x="{x0 + w - 10}" y="{48 + 14 * i}" font-size="11" text-anchor="end" fill="{c}">{label}</text>')
    return "\n".join(out)


def main():
    if len(sys.argv) < 3:
        sys.exit(__doc__)
    runs = []
    for arg in sys.argv[2:]:
        label, _, path = arg.partition("=")
        loss, val = read(path)
        runs.append((label, {"loss": loss, "val": val}))
    body = panel(runs, "loss", 0, "training loss (epoch mean)", "||C - C_gt||^2") + "\n" + \
        panel(runs, "val", 440, "validation error", "mean geodesic error x100")
    with open(sys.argv[1], "w") as f:
        f.write(f'<svg xmlns="http://www.w3.org/2000/svg" width="880" height="300" font-family="sans-serif">\n{body}\n</svg>\n')


if __name__ == "__main__":
    main()
