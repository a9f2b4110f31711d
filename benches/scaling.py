#!/usr/bin/env python3
"""Time against image size and volume size, per method, with the fitted exponents.

    python3 benches/scaling.py [--dvr PATH] [--frames 3] [--warmup 1] [--out DIR]
        [--methods slice3d,slice2d,raycast,raycast-multipass]

Two series per method (slice3d, slice2d, raycast, raycast-multipass), each a `dvr bench` run
of the same scene (a u8 sphere-and-shells volume written as .raw + .json, a semi-transparent
transfer function, an oblique camera, step of half a voxel of the 128^3 volume):

- image size 128^2, 256^2, 512^2, 1024^2 on the 128^3 volume;
- volume size 64^3, 128^3, 256^3, 512^3 (u8) at 256^2, the step following the voxel (half a
  voxel), so samples per ray grow with the side.

Reported per cell: the GPU time (median of `--frames` after `--warmup`), the fragments or ray
samples `dvr bench` counts, and the allocator's device memory; a cell the device refuses (its
memory, its image limits) is reported as refused with dvr's one-line reason. Per series the
exponent of a least-squares fit of log time on log pixels (image series; expect 1) or on log
side (volume series: pixels fixed, samples per ray proportional to the side, so expect 1).
Markdown tables go to stdout, progress to stderr, every cell to DIR/scaling.json.

Standard library only (numpy, when installed, only writes the volumes faster). Volumes go to
--out (default a temporary directory); 512^3 u8 is 128 MiB.
"""

import argparse
import json
import math
import os
import subprocess
import sys
import tempfile
from pathlib import Path

METHODS = ["slice3d", "slice2d", "raycast", "raycast-multipass"]
IMAGE_SIDES = [128, 256, 512, 1024]
VOLUME_SIDES = [64, 128, 256, 512]

SCENE = """[volume]
path = "{volume}"

[transfer]
points = [[0.0, 0,0,0, 0.0], [0.2, 0,0,0, 0.0], [0.4, 0.9,0.6,0.4, 0.02], [0.7, 0.5,0.7,1.0, 0.1], [1.0, 1,1,1, 0.4]]

[camera]
eye = [1.4, 0.9, 1.8]
target = [0.0, 0.0, 0.0]
up = [0.0, 1.0, 0.0]
fov_y = 30.0
width = {side}
height = {side}

[render]
method = "{method}"
step = {step}
framebuffer = "rgba16f"
"""


def write_volume(directory: Path, n: int) -> Path:
    """A u8 n^3 volume: nested spherical shells with a radial ramp (some empty space)."""
    path = directory / f"shells{n}.raw"
    if not path.exists():
        c = (n - 1) / 2.0
        try:
            import numpy as np  # optional: only makes the large volumes quick to write
            axis = (np.arange(n, dtype=np.float32) - c) / c
            with open(path, "wb") as out:
                for k in range(n):
                    r = np.sqrt(axis[None, :] ** 2 + axis[:, None] ** 2 + axis[k] ** 2)
                    value = np.where(r < 1.0, (1.0 - r) * (0.75 + 0.25 * np.cos(r * 18.0)), 0.0)
                    out.write((255 * np.clip(value, 0.0, 1.0)).astype(np.uint8).tobytes())
        except ImportError:
            with open(path, "wb") as out:
                for k in range(n):
                    rows = bytearray()
                    for j in range(n):
                        base = ((j - c) / c) ** 2 + ((k - c) / c) ** 2
                        for i in range(n):
                            r = math.sqrt(((i - c) / c) ** 2 + base)
                            value = (1.0 - r) * (0.75 + 0.25 * math.cos(r * 18.0)) if r < 1.0 else 0.0
                            rows.append(int(255 * min(max(value, 0.0), 1.0)))
                    out.write(rows)
        (directory / f"shells{n}.json").write_text(
            json.dumps({"dims": [n, n, n], "dtype": "u8"}))
    return path


def bench(dvr: str, scene: Path, frames: int, warmup: int) -> dict:
    env = dict(os.environ)
    env.setdefault("DVR_VALIDATION", "0")
    env.setdefault("VK_LOADER_DEBUG", "error")
    run = subprocess.run([dvr, "bench", str(scene), "--json", "--frames", str(frames),
                          "--warmup", str(warmup)], capture_output=True, text=True, env=env)
    if run.returncode != 0:
        reason = (run.stderr.strip().splitlines() or ["(no message)"])[-1]
        return {"refused": reason}
    result = json.loads(run.stdout.strip().splitlines()[-1])
    return {
        "gpu_ms": result["gpu_ms_median"],
        "work": result.get("samples") or result.get("fragments"),
        "device_bytes": result["memory"]["last"]["allocated_bytes"],
    }


def fit(xs, ys):
    """Slope of the least-squares line through (log x, log y)."""
    points = [(math.log(x), math.log(y)) for x, y in zip(xs, ys) if x and y]
    if len(points) < 2:
        return float("nan")
    mx = sum(p[0] for p in points) / len(points)
    my = sum(p[1] for p in points) / len(points)
    sxx = sum((p[0] - mx) ** 2 for p in points)
    sxy = sum((p[0] - mx) * (p[1] - my) for p in points)
    return sxy / sxx if sxx else float("nan")


def main() -> int:
    here = Path(__file__).resolve().parent.parent
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--dvr", default=str(here / "target" / "release" / "dvr"))
    parser.add_argument("--frames", type=int, default=3)
    parser.add_argument("--warmup", type=int, default=1)
    parser.add_argument("--out", type=Path)
    parser.add_argument("--methods", default=",".join(METHODS))
    args = parser.parse_args()
    if not Path(args.dvr).is_file():
        print(f"scaling: no dvr binary at {args.dvr} (cargo build --release)", file=sys.stderr)
        return 2
    out = args.out or Path(tempfile.mkdtemp(prefix="dvr-scaling-"))
    out.mkdir(parents=True, exist_ok=True)
    methods = args.methods.split(",")
    rows = []

    def cell(method, volume_side, image_side):
        volume = write_volume(out, volume_side)
        scene = out / f"{method}-{volume_side}-{image_side}.toml"
        # Half a voxel of the volume's side in box units (the box is [-0.5, 0.5]^3).
        scene.write_text(SCENE.format(volume=volume, side=image_side, method=method,
                                      step=0.5 / volume_side))
        result = bench(args.dvr, scene, args.frames, args.warmup)
        result.update(method=method, volume=volume_side, image=image_side)
        rows.append(result)
        shown = result.get("refused") or f"{result['gpu_ms']:.1f} ms"
        print(f"scaling: {method} {volume_side}^3 at {image_side}^2: {shown}", file=sys.stderr)
        return result

    print("| method | series | " + " | ".join(
        [f"{s}^2" for s in IMAGE_SIDES]) + " | exponent (time ~ pixels^e) |")
    print("|---|---|" + "---:|" * (len(IMAGE_SIDES) + 1))
    volume_lines = []
    for method in methods:
        image = [cell(method, 128, side) for side in IMAGE_SIDES]
        ok = [r for r in image if "gpu_ms" in r]
        e = fit([r["image"] ** 2 for r in ok], [r["gpu_ms"] for r in ok])
        print(f"| {method} | 128^3, image | " + " | ".join(
            r.get("refused", "refused") if "gpu_ms" not in r else f"{r['gpu_ms']:.1f} ms"
            for r in image) + f" | {e:.2f} |")
        volume = [cell(method, side, 256) for side in VOLUME_SIDES]
        ok = [r for r in volume if "gpu_ms" in r]
        e_side = fit([r["volume"] for r in ok], [r["gpu_ms"] for r in ok])
        volume_lines.append(f"| {method} | volume at 256^2 | " + " | ".join(
            "refused" if "gpu_ms" not in r else
            f"{r['gpu_ms']:.1f} ms, {r['device_bytes'] / 2 ** 20:.0f} MiB"
            for r in volume) + f" | {e_side:.2f} |")
    print()
    print("| method | series | " + " | ".join(
        [f"{s}^3" for s in VOLUME_SIDES]) + " | exponent (time ~ side^e) |")
    print("|---|---|" + "---:|" * (len(VOLUME_SIDES) + 1))
    for line in volume_lines:
        print(line)
    refused = [r for r in rows if "refused" in r]
    for r in refused:
        print(f"\nrefused: {r['method']} {r['volume']}^3 at {r['image']}^2: {r['refused']}")
    (out / "scaling.json").write_text(json.dumps(rows, indent=1))
    print(f"\nscaling: results in {out / 'scaling.json'}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
