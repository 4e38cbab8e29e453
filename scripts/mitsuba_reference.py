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
import json, sys, os, tempfile, pathlib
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

# Parse our own OBJ + MTL (polygons, one material per face run).
mats, cur = {}, None
for line in open(str(stem) + ".mtl"):
    w = line.split()
    if not w: continue
    if w[0] == "newmtl": cur = w[1]; mats[cur] = {"Kd": [0.5] * 3, "Ke": [0.0] * 3}
    elif w[0] in ("Kd", "Ke"): mats[cur][w[0]] = [float(x) for x in w[1:4]]
verts, faces, cur = [], {}, None
for line in open(str(stem) + ".obj"):
    w = line.split()
    if not w: continue
    if w[0] == "v": verts.append([float(x) for x in w[1:4]])
    elif w[0] == "usemtl": cur = w[1]
    elif w[0] == "f":
        idx = [int(x.split("/")[0]) - 1 for x in w[1:]]
        for k in range(1, len(idx) - 1):  # fan: the exported polygons are convex
            faces.setdefault(cur, []).append((idx[0], idx[k], idx[k + 1]))

tmp = tempfile.mkdtemp()
scene = {"type": "scene",
         "integrator": {"type": "path", "max_depth": -1, "rr_depth": 8, "hide_emitters": False}}
for name, tris in faces.items():
    path = os.path.join(tmp, f"{name}.obj")
    with open(path, "w") as f:
        for t in tris:
            for i in t: f.write("v %r %r %r\n" % tuple(verts[i]))
        for k in range(len(tris)): f.write(f"f {3*k+1} {3*k+2} {3*k+3}\n")
    m = mats[name]
    shape = {"type": "obj", "filename": path, "face_normals": True,
             "bsdf": {"type": "diffuse", "reflectance": {"type": "rgb", "value": m["Kd"]}}}
    if max(m["Ke"]) > 0:
        shape["emitter"] = {"type": "area", "radiance": {"type": "rgb", "value": m["Ke"]}}
    scene[name] = shape
scene["camera"] = {
    "type": "perspective", "fov": camera["fov_y_deg"], "fov_axis": "y",
    "to_world": T().look_at(origin=camera["eye"], target=camera["look_at"], up=camera["up"]),
    "film": {"type": "hdrfilm", "width": camera["width"], "height": camera["height"],
             "rfilter": {"type": "box"}, "pixel_format": "rgb"},
    "sampler": {"type": "stratified", "sample_count": spp}}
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
