#!/usr/bin/env python3
"""Equal-error timing against Mitsuba 3 on the built-in Cornell box, in one run.

    python3 -m venv .venv-mitsuba && .venv-mitsuba/bin/pip install mitsuba numpy matplotlib
    apt-get install libllvm19
    cargo build --release
    .venv-mitsuba/bin/python scripts/equal_error.py docs

1. A high-sample Mitsuba reference (REF_SPP, default 8192) at 512 x 512.
2. Mitsuba at 1, 2, 4, ... spp: render time and relative RMSE against the reference.
3. radiosity (final gather) at several sample counts: whole wall time of `radiosity render`
   (load, mesh, form factors, solve, render) and relative RMSE; plus the time of a second
   camera's re-render from the saved solution is reported by the run itself.
4. The time Mitsuba needs to reach radiosity's error (log-log interpolation), the ratio, a
   table (docs/comparison.md), images and a plot of error against time.
"""
import json, os, subprocess, sys, time, pathlib
import numpy as np
import mitsuba as mi
mi.set_variant("llvm_ad_rgb")
sys.path.insert(0, os.path.dirname(__file__))
import mitsuba_scene

out = pathlib.Path(sys.argv[1] if len(sys.argv) > 1 else "docs")
out.mkdir(exist_ok=True)
exe = os.environ.get("RADIOSITY", "target/release/radiosity")
ref_spp = int(os.environ.get("REF_SPP", "8192"))
size = int(os.environ.get("SIZE", "512"))
work = pathlib.Path("/tmp/radiosity-equal-error"); work.mkdir(exist_ok=True)
subprocess.run([exe, "scene", "cornell-box", "--out", str(work)], check=True, capture_output=True)
camera = json.load(open(work / "cornell-box.camera.json")); camera["width"] = camera["height"] = size
json.dump(camera, open(work / "camera.json", "w"))

def rmse(a, b):
    return float(np.sqrt(((a - b) ** 2).mean()) / np.sqrt((b ** 2).mean()))

def mitsuba(spp, seed):
    sc = mi.load_dict(mitsuba_scene.load(work / "cornell-box", camera, spp))
    mi.render(sc, spp=1, seed=999)  # JIT warm-up, not timed
    t = time.perf_counter()
    img = np.array(mi.render(sc, spp=spp, seed=seed))
    return img, time.perf_counter() - t

ref_path = work / f"reference-{size}-{ref_spp}.exr"
if ref_path.exists():
    ref = np.array(mi.Bitmap(str(ref_path)))
else:
    ref, _ = mitsuba(ref_spp, 12345)
    mi.util.write_bitmap(str(ref_path), ref)
mi.util.write_bitmap(str(out / "cornell-box-reference.exr"), ref) if os.environ.get("KEEP_EXR") else None

mts = []
spp = 1
while spp <= int(os.environ.get("MAX_SPP", "1024")):
    img, t = mitsuba(spp, spp)
    mts.append((spp, t, rmse(img, ref)))
    print(f"mitsuba {spp} spp: {t:.2f} s, relative RMSE {mts[-1][2]:.4f}", flush=True)
    spp *= 2

ours = []
for spp, lights, gathers, patches in [(4, 2, 2, 1000), (16, 4, 4, 1000), (64, 4, 4, 1000), (64, 8, 8, 4000)]:
    d = work / f"ours-{spp}-{lights}-{gathers}-{patches}"
    t = time.perf_counter()
    subprocess.run([exe, "render", "--camera", str(work / "camera.json"), "--out", str(d), "--spp", str(spp),
                    "--light-samples", str(lights), "--gather-rays", str(gathers), "--patches", str(patches)],
                   check=True, capture_output=True)
    wall = time.perf_counter() - t
    img = np.array(mi.Bitmap(str(d / "cornell-box.exr")))
    rep = json.load(open(d / "cornell-box.json"))
    ours.append((spp, lights, gathers, patches, wall, rmse(img, ref), rep["timings_s"], d))
    print(f"radiosity gather spp {spp} ({lights}+{gathers}), {patches} patches: {wall:.2f} s, relative RMSE {ours[-1][5]:.4f}", flush=True)

def mitsuba_time_at(err):
    pts = sorted((e, t) for _, t, e in mts)
    es = np.log([e for e, _ in pts]); ts = np.log([t for _, t in pts])
    if err < pts[0][0]:
        # Beyond the ladder: extrapolate with Monte Carlo's error ~ 1/sqrt(time).
        e0, t0 = pts[0]
        return t0 * (e0 / err) ** 2, True
    return float(np.exp(np.interp(np.log(err), es, ts))), False

lines = ["| radiosity run | wall s | relative RMSE | Mitsuba s to the same error | speed-up |", "|---|---:|---:|---:|---:|"]
for spp, lights, gathers, patches, wall, err, timings, d in ours:
    tm, extra = mitsuba_time_at(err)
    lines.append(f"| gather, {patches} patches, {spp} spp x ({lights} light + {gathers} gather) | {wall:.2f} | {100*err:.2f} % | {tm:.2f}{' (extrapolated)' if extra else ''} | {tm/wall:.1f}x |")
lines += ["", "| Mitsuba spp | render s | relative RMSE |", "|---:|---:|---:|"]
lines += [f"| {s} | {t:.2f} | {100*e:.2f} % |" for s, t, e in mts]
table = "\n".join(lines)
print(table)

best = min(ours, key=lambda r: r[5])
subprocess.run([exe, "compare", str(best[7] / "cornell-box.exr"), str(ref_path), "--diff", str(out / "cornell-box-diff.png")], check=True)
import shutil
shutil.copy(best[7] / "cornell-box.png", out / "cornell-box-gather.png")
rep = json.load(open(best[7] / "cornell-box.json"))
scale = rep["exposure_scale"]
srgb = lambda x: np.where(x <= 0.0031308, 12.92 * x, 1.055 * np.power(np.maximum(x, 1e-12), 1 / 2.4) - 0.055)
mi.util.write_bitmap(str(out / "cornell-box-mitsuba.png"), (np.clip(srgb(np.clip(ref * scale, 0, 1)), 0, 1) * 255 + 0.5).astype(np.uint8))
try:
    import matplotlib; matplotlib.use("Agg"); import matplotlib.pyplot as plt
    plt.figure(figsize=(6, 4))
    plt.loglog([t for _, t, _ in mts], [e for _, _, e in mts], "o-", label="Mitsuba 3 path tracer")
    plt.loglog([r[4] for r in ours], [r[5] for r in ours], "s-", label="radiosity (final gather, whole run)")
    plt.xlabel("time (s, 2 cores)"); plt.ylabel("relative RMSE vs reference"); plt.grid(True, which="both", alpha=0.3)
    plt.legend(); plt.title(f"Cornell box {size}x{size}"); plt.tight_layout()
    plt.savefig(out / "error-vs-time.png", dpi=110)
except ImportError:
    print("matplotlib missing: no plot")
open(out / "comparison-table.md", "w").write(table + "\n")
