#!/usr/bin/env python3
"""Training curves of gfm-train runs as one SVG, one colour per run: the training loss
(mean over windows of about 1% of the steps, log scale) and the validation error.
Standard library only.

    bench/plot_training.py OUT.svg LABEL=RUN/log.jsonl [LABEL=...]
"""
import json
import math
import sys

COLORS = ["#1f77b4", "#d62728", "#2ca02c", "#9467bd", "#ff7f0e", "#8c564b", "#17becf", "#7f7f7f"]
W, H, LEFT, TOP, BOTTOM = 440, 320, 58, 30, 40


def read(path):
    steps, val = [], []
    with open(path) as f:
        for line in f:
            try:
                r = json.loads(line)
            except ValueError:
                continue
            if "loss" in r:
                steps.append((r["step"], r["loss"]))
            if "val_error" in r:
                val.append((r["step"], 100 * r["val_error"]))
    window = max(1, min(20, len(steps)), len(steps) // 100)
    loss = []
    for i in range(0, len(steps), window):  # the last window may be shorter
        chunk = steps[i:i + window]
        loss.append((chunk[-1][0], sum(l for _, l in chunk) / len(chunk)))
    return loss, val


def nice_ticks(lo, hi, n=4):
    raw = (hi - lo) / n
    mag = 10 ** math.floor(math.log10(raw))
    step = min((m * mag for m in (1, 2, 2.5, 5, 10) if m * mag >= raw), default=mag * 10)
    t = math.ceil(lo / step) * step
    out = []
    while t <= hi + 1e-12:
        out.append(t)
        t += step
    return out


def panel(series, x0, title, ylabel, log_y, dots):
    pts = [p for _, s in series for p in s]
    if not pts:
        return ""
    xmax = max(p[0] for p in pts) or 1
    ys = [p[1] for p in pts]
    if log_y and min(ys) <= 0:
        log_y = False
    if log_y:
        lo = 10 ** math.floor(math.log10(min(ys)))
        hi = max(10 ** math.ceil(math.log10(max(ys))), 10 * lo)
        fy = lambda y: (math.log10(y) - math.log10(lo)) / (math.log10(hi) - math.log10(lo))
        yticks = [lo * 10 ** i for i in range(round(math.log10(hi / lo)) + 1)]
    else:
        span = (max(ys) - min(ys)) or max(ys) * 0.1 or 1
        lo, hi = min(ys) - 0.15 * span, max(ys) + 0.15 * span
        fy = lambda y: (y - lo) / (hi - lo)
        yticks = nice_ticks(lo, hi)
    pw, ph = W - LEFT - 10, H - TOP - BOTTOM
    px = lambda x: x0 + LEFT + pw * x / xmax
    py = lambda y: TOP + ph * (1 - fy(y))
    out = [f'<text x="{x0 + LEFT + pw / 2}" y="18" text-anchor="middle" font-size="14">{title}</text>',
           f'<rect x="{x0 + LEFT}" y="{TOP}" width="{pw}" height="{ph}" fill="none" stroke="#444"/>',
           f'<text x="{x0 + 12}" y="{TOP + ph / 2}" font-size="11" text-anchor="middle" '
           f'transform="rotate(-90 {x0 + 12} {TOP + ph / 2})">{ylabel}</text>',
           f'<text x="{x0 + LEFT + pw / 2}" y="{H - 6}" font-size="11" text-anchor="middle">training step</text>']
    for t in yticks:
        out.append(f'<line x1="{x0 + LEFT}" x2="{x0 + LEFT + pw}" y1="{py(t):.1f}" y2="{py(t):.1f}" stroke="#ddd"/>')
        out.append(f'<text x="{x0 + LEFT - 4}" y="{py(t) + 3:.1f}" font-size="10" text-anchor="end">{t:g}</text>')
    for t in nice_ticks(0, xmax):
        out.append(f'<text x="{px(t):.1f}" y="{TOP + ph + 14}" font-size="10" text-anchor="middle">{t:g}</text>')
    for i, (label, s) in enumerate(series):
        if not s:
            continue
        c = COLORS[i % len(COLORS)]
        xy = " ".join(f"{px(x):.1f},{py(y):.1f}" for x, y in s)
        out.append(f'<polyline points="{xy}" fill="none" stroke="{c}" stroke-width="1.5"/>')
        if dots:
            out += [f'<circle cx="{px(x):.1f}" cy="{py(y):.1f}" r="3" fill="{c}"/>' for x, y in s]
        out.append(f'<text x="{x0 + LEFT + pw - 6}" y="{TOP + 16 + 14 * i}" font-size="11" text-anchor="end" '
                   f'fill="{c}">{label}</text>')
    return "\n".join(out)


def main():
    if len(sys.argv) < 3:
        sys.exit(__doc__)
    runs = []
    for arg in sys.argv[2:]:
        label, _, path = arg.partition("=")
        runs.append((label,) + read(path))
    body = panel([(l, loss) for l, loss, _ in runs], 0, "training loss", "||C - C_gt||² (window mean)", True, False) + \
        "\n" + panel([(l, val) for l, _, val in runs], W, "validation error", "mean geodesic error ×100", False, True)
    with open(sys.argv[1], "w", encoding="utf-8") as f:
        f.write(f'<svg xmlns="http://www.w3.org/2000/svg" width="{2 * W}" height="{H}" font-family="sans-serif">\n'
                f'<rect width="100%" height="100%" fill="white"/>\n{body}\n</svg>\n')


if __name__ == "__main__":
    main()
