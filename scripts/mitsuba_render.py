#!/usr/bin/env python3
"""Render any scene exported by `radiosity scene` with Mitsuba 3 (llvm_ad_rgb, one-sided
diffuse, as in radiosity) from a camera JSON, and print the wall time: the independent
reference for `radiosity compare` on scenes other than the built-in Cornell box.

    .venv-mitsuba/bin/python scripts/mitsuba_render.py STEM CAMERA.json OUT.exr SPP [SEED]

STEM is the exported OBJ/MTL without extension (e.g. /tmp/sphere/CornellBox-Sphere).
"""
import json, sys, time, pathlib
import mitsuba as mi

mi.set_variant("llvm_ad_rgb")
sys.path.insert(0, str(pathlib.Path(__file__).parent))
import mitsuba_scene

stem, cam_path, out, spp = sys.argv[1], sys.argv[2], sys.argv[3], int(sys.argv[4])
seed = int(sys.argv[5]) if len(sys.argv) > 5 else 0
camera = json.load(open(cam_path))
scene = mi.load_dict(mitsuba_scene.load(stem, camera, spp))
t = time.time()
img = mi.render(scene, spp=spp, seed=seed)
mi.util.write_bitmap(out, img)
print(json.dumps({"spp": spp, "seconds": time.time() - t, "out": out}))
