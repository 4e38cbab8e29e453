#!/usr/bin/env python3
"""Average the passes of `scripts/mitsuba_passes.py` into two independent halves (odd and even
seeds), for `radiosity compare OURS.exr half-a.exr --noise half-b.exr`, which compares against
their mean and subtracts the reference's own noise (measured from the halves' difference).

    .venv-mitsuba/bin/python scripts/reference_halves.py PASSDIR [MAX_PASSES]

Writes PASSDIR/half-a.exr, PASSDIR/half-b.exr and PASSDIR/reference.exr (the mean), and prints
the spp and the reference's relative noise (RMSE of the mean against the truth, estimated).
"""
import json, sys, pathlib
import numpy as np
import mitsuba as mi

mi.set_variant("scalar_rgb")
d = pathlib.Path(sys.argv[1])
limit = int(sys.argv[2]) if len(sys.argv) > 2 else 10**9
log = [p for p in json.load(open(d / "passes.json")) if (d / p["file"]).exists()]
log = sorted(log, key=lambda p: p["seed"])[: limit - limit % 2]
if len(log) % 2:
    log = log[:-1]
if len(log) < 2:
    sys.exit("need at least two passes")
imgs = [np.array(mi.Bitmap(str(d / p["file"])), dtype=np.float64)[..., :3] for p in log]
a = np.mean(imgs[0::2], axis=0)
b = np.mean(imgs[1::2], axis=0)
for name, img in [("half-a", a), ("half-b", b), ("reference", (a + b) / 2)]:
    mi.Bitmap(img.astype(np.float32), mi.Bitmap.PixelFormat.RGB).write(str(d / f"{name}.exr"))
r = (a + b) / 2
noise2 = np.mean((a - b) ** 2) / 4
print(json.dumps({
    "passes": len(log),
    "spp": sum(p["spp"] for p in log),
    "reference_relative_noise": float(np.sqrt(noise2 / (np.mean(r ** 2) - noise2))),
}))
