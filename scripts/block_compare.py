#!/usr/bin/env python3
"""Compare renders with a noisy reference given as two halves at K x K block resolution:
prints the relative RMSE with the reference's noise subtracted (as `radiosity compare
--noise`, after averaging K x K blocks, which takes most of both images' noise out and leaves
the systematic error), and writes a false-colour block difference for the first image (red:
brighter than the reference, blue: darker, saturating at 30 %).

    .venv-mitsuba/bin/python scripts/block_compare.py K HALF_A.exr HALF_B.exr DIFF.png IMAGE.exr...
"""
import sys
import numpy as np
import mitsuba as mi

mi.set_variant("scalar_rgb")
k = int(sys.argv[1])
half_a, half_b, diff_png, images = sys.argv[2], sys.argv[3], sys.argv[4], sys.argv[5:]
load = lambda f: np.array(mi.Bitmap(f), dtype=np.float64)[..., :3]


def blocks(x):
    h, w = x.shape[0] // k * k, x.shape[1] // k * k
    return x[:h, :w].reshape(h // k, k, w // k, k, 3).mean(axis=(1, 3))


a, b = blocks(load(half_a)), blocks(load(half_b))
r = (a + b) / 2
noise = np.sum((a - b) ** 2 / 4)
norm = np.sum(r ** 2) - noise
for i, f in enumerate(images):
    o = blocks(load(f))
    se = np.sum((o - r) ** 2) - noise
    print(f"{f}: {k}x{k} blocks: relative RMSE {np.sqrt(max(se, 0) / norm) * 100:.2f} % "
          f"(reference noise {np.sqrt(noise / norm) * 100:.2f} % subtracted), mean bias {(o.mean() / r.mean() - 1) * 100:+.2f} %")
    if i == 0:
        d = np.clip((o - r).mean(axis=2) / r.mean() / 0.3, -1, 1)
        img = np.stack([1 - np.clip(-d, 0, 1), 1 - np.abs(d), 1 - np.clip(d, 0, 1)], axis=2)
        img = np.kron(img, np.ones((k, k, 1)))
        mi.Bitmap((img * 255).astype(np.uint8), mi.Bitmap.PixelFormat.RGB).write(diff_png)
