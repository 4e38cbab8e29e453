#!/usr/bin/env python3
"""Render the Cornell box exported by `radiosity scene` with Mitsuba 3 (an independent path
tracer) and write the reference image and probe irradiances that the tests compare against.

    python3 -m venv .venv-mitsuba && .venv-mitsuba/bin/pip install mitsuba numpy
    apt-get install libllvm19          # Mitsuba's llvm_ad_rgb variant needs it
    cargo run --release -- scene cornell-box --out /tmp/cbox
    .venv-mitsuba/bin/python scripts/mitsuba_reference.py /tmp/cbox/cornell-box tests/reference

Writes OUT/cornell-box-mitsuba.exr (linear RGB radiance, box-filtered pixels, the camera of
OUT/probes.json's "camera") and OUT/cornell-box-mitsuba-probes.json (irradiance per probe from
an `irradiancemeter` on a tiny disk just above the surface). Both are one-sided Lambertian, as
in radiosity: a face reflects and emits on its counter-clockwise front only.
"""
import json, sys, os, pathlib
import numpy as np
import mitsuba as mi

mi.set_variant("llvm_ad_rgb")
from mitsuba import ScalarTransform4f as T

stem = pathlib.Path(sys.argv[1])           # e.g. /tmp/cbox/cornell-box (without extension)
out = pathlib.Path(sys.argv[2])
spp = int(os.environ.get("SPP", "4096"))
probe_spp = int(os.environ.get("PROBE_SPP", "262144"))
probes = json.load(open(out / "probes.json"))
camera = probes["camera"]

sys.path.insert(0, os.path.dirname(__file__))
import mitsuba_scene
scene = mitsuba_scene.load(stem, camera, spp, sampler="stratified")
sc = mi.load_dict(scene)
img = mi.render(sc, seed=1)
mi.util.write_bitmap(str(out / "cornell-box-mitsuba.exr"), img)
del scene["camera"]
results = []
for k, p in enumerate(probes["probes"]):
    n = np.array(p["n"], float); n /= np.linalg.norm(n)
    o = np.array(p["p"], float) + 1e-5 * n
    up = [0, 0, 1] if abs(n[2]) < 0.9 else [1, 0, 0]
    one = dict(scene)
    one["probe"] = {
        "type": "disk", "bsdf": {"type": "null"},
        "to_world": T().look_at(origin=o.tolist(), target=(o + n).tolist(), up=up) @ T().scale(1e-4),
        "sensor": {"type": "irradiancemeter",
                   "film": {"type": "hdrfilm", "width": 1, "height": 1, "rfilter": {"type": "box"}, "pixel_format": "rgb"},
                   "sampler": {"type": "independent", "sample_count": probe_spp}}}
    v = np.array(mi.render(mi.load_dict(one), seed=7 + k)).reshape(-1)[:3]
    results.append({"name": p["name"], "p": p["p"], "n": p["n"], "irradiance": [float(x) for x in v]})
    print(p["name"], results[-1]["irradiance"])
json.dump({"renderer": f"Mitsuba {mi.__version__} llvm_ad_rgb path tracer, max_depth -1",
           "image_spp": spp, "probe_samples": probe_spp, "probes": results},
          open(out / "cornell-box-mitsuba-probes.json", "w"), indent=1)
