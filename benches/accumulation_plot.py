#!/usr/bin/env python3
"""Plots `dvr sweep --preset accumulation`'s results: RMSE against the reference by slice count,
one line per framebuffer format and compositing order (docs/ACCURACY.md).

    dvr sweep benches/scenes/accumulation.toml --preset accumulation --out DIR --frames 1 --warmup 0
    python3 benches/accumulation_plot.py DIR [OUT.png]

Needs matplotlib (`pip install matplotlib`); prints the table as Markdown either way.
"""
import csv
import sys
from pathlib import Path

FORMATS = ["rgba8", "rgba16f", "rgba32f"]
ORDERS = ["under", "over"]


def main() -> int:
    if len(sys.argv) < 2:
        print(__doc__.strip(), file=sys.stderr)
        return 2
    directory = Path(sys.argv[1])
    out = Path(sys.argv[2]) if len(sys.argv) > 2 else directory / "accumulation.png"
    rows = list(csv.DictReader(open(directory / "results.csv", newline="")))
    table = {}
    for row in rows:
        if row["failure"]:
            continue
        key = (int(row["vary_slices"]), row["vary_framebuffer"], row["vary_compositing"])
        table[key] = float(row["rmse"])
    counts = sorted({k[0] for k in table})
    header = ["slices"] + [f"{f} {o}" for f in FORMATS for o in ORDERS]
    print("| " + " | ".join(header) + " |")
    print("|" + "---|" * len(header))
    for n in counts:
        cells = [f"{table[(n, f, o)]:.2e}" if (n, f, o) in table else "" for f in FORMATS for o in ORDERS]
        print(f"| {n} | " + " | ".join(cells) + " |")
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        print("matplotlib is not installed: no plot", file=sys.stderr)
        return 0
    fig, ax = plt.subplots(figsize=(7, 4.5))
    for f in FORMATS:
        for o in ORDERS:
            points = [(n, table[(n, f, o)]) for n in counts if (n, f, o) in table]
            ax.plot(*zip(*points), marker="o", linestyle="-" if o == "under" else "--", label=f"{f} {o}")
    ax.set_xscale("log", base=2)
    ax.set_yscale("log")
    ax.set_xlabel("slices across the volume")
    ax.set_ylabel("RMSE against the reference")
    ax.set_title("Accumulation precision: a constant medium, slice3d")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend()
    fig.tight_layout()
    fig.savefig(out, dpi=100)
    print(f"wrote {out}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
