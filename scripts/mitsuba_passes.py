#!/usr/bin/env python3
"""Render a long Mitsuba 3 reference as independent passes, so that it can be stopped at any
time and its own noise can be measured: pass k uses seed k and writes OUTDIR/pass-KKK.exr, and
OUTDIR/passes.json lists the passes with their spp and wall seconds.

    .venv-mitsuba/bin/python scripts/mitsuba_passes.py STEM CAMERA.json OUTDIR SPP_PER_PASS PASSES

`scripts/reference_stats.py` then averages the passes into two independent halves; the
difference of the halves measures the reference's own noise, which `radiosity compare --noise`
subtracts from the error (hard scenes such as the Veach door, lit only through a door gap,
never converge to a clean picture on a laptop CPU). Same scene conversion as
`scripts/mitsuba_render.py` (one-sided Lambertian, unlimited depth).
"""
import json, sys, time, pathlib
import mitsuba as mi

mi.set_variant("llvm_ad_rgb")
sys.path.insert(0, str(pathlib.Path(__file__).parent))
import mitsuba_scene

stem, cam_path, outdir = sys.argv[1], sys.argv[2], pathlib.Path(sys.argv[3])
spp, passes = int(sys.argv[4]), int(sys.argv[5])
outdir.mkdir(parents=True, exist_ok=True)
camera = json.load(open(cam_path))
scene = mi.load_dict(mitsuba_scene.load(stem, camera, spp))
log_path = outdir / "passes.json"
log = json.load(open(log_path)) if log_path.exists() else []
log = [p for p in log if (outdir / p["file"]).exists() and (outdir / p["file"]).stat().st_size > 0]
done = {p["seed"] for p in log}
for seed in range(1, passes + 1):
    if seed in done:
        continue
    t = time.time()
    img = mi.render(scene, spp=spp, seed=seed)
    out = outdir / f"pass-{seed:03d}.exr"
    tmp = outdir / f".pass-{seed:03d}.tmp.exr"
    mi.util.write_bitmap(str(tmp), img, write_async=False)
    tmp.rename(out)
    log.append({"seed": seed, "spp": spp, "seconds": time.time() - t, "file": out.name})
    json.dump(log, open(log_path, "w"), indent=1)
    print(json.dumps(log[-1]), flush=True)
