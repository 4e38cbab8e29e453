#!/usr/bin/env python3
"""Casts the same ray files through Embree (PyPI `embreex`) and through `radiosity bench rays`,
in the same run, and prints the comparison table with the ratio column.

    scripts/bench_rays_vs_embree.sh            # creates .venv-embree, then runs this

For each scene: `radiosity scene` exports its triangles as OBJ, `radiosity bench rays
--generate` writes 1M random patch-to-patch occlusion segments, Embree answers
`occluded` for every ray (one thread, and two threads on halves of the rays), and
`radiosity bench rays` casts the same file. It also checks that both agree ray by ray.
With BATCH=1 ours casts through `--batch` (the batch traversal the solver's refinement
uses: several rays in flight at once, answers bit-identical to one ray at a time); Embree is
called one ray at a time either way (embreex exposes `rtcOccluded1` only).
"""
import json, os, re, subprocess, sys, tempfile, time, pathlib
from concurrent.futures import ThreadPoolExecutor
import numpy as np
from embreex import rtcore_scene as rtcs
from embreex.mesh_construction import TriangleMesh

exe = os.environ.get("RADIOSITY", "target/release/radiosity")
scenes = sys.argv[1:] or ["cornell-quads", "cornell-quads-split", "boxes-540", "terrain-1080"]
n_rays = int(os.environ.get("RAYS", "1000000"))
# The machines are shared and noisy: every rate is the best of REPEAT runs, for both casters.
repeat = int(os.environ.get("REPEAT", "3"))
batch = ("--batch",) if os.environ.get("BATCH") else ()
tmp = pathlib.Path(tempfile.mkdtemp())

def load_obj(path):
    verts, tris = [], []
    for line in open(path):
        w = line.split()
        if not w: continue
        if w[0] == "v": verts.append([float(x) for x in w[1:4]])
        elif w[0] == "f":
            idx = [int(x.split("/")[0]) - 1 for x in w[1:]]
            for k in range(1, len(idx) - 1):
                tris.append([verts[idx[0]], verts[idx[k]], verts[idx[k + 1]]])
    return np.array(tris, dtype=np.float32)

def ours(scene, rays, threads, extra=()):
    out = subprocess.run([exe, "bench", "rays", scene, "--rays", str(rays), "--threads", str(threads), "--hits-out", str(rays) + ".hits", *extra],
                         check=True, capture_output=True, text=True).stdout
    rates = {int(m.group(1)): float(m.group(2)) * 1e6 for m in re.finditer(r"^\| (\d+) \| ([\d.]+)M \| (\d+) of", out, re.M)}
    hits = [int(m.group(3)) for m in re.finditer(r"^\| (\d+) \| ([\d.]+)M \| (\d+) of", out, re.M)][0]
    build = float(re.search(r"BVH build ([\d.]+) ms", out).group(1))
    return rates, hits, build

rows = []
for scene in scenes:
    subprocess.run([exe, "scene", scene, "--out", str(tmp)], check=True, capture_output=True)
    rays_path = tmp / f"{scene}.rays"
    subprocess.run([exe, "bench", "rays", scene, "--generate", str(n_rays), "--seed", "1", "--rays", str(rays_path)],
                   check=True, capture_output=True)
    tris = load_obj(tmp / f"{scene}.obj")
    r = np.fromfile(rays_path, dtype="<f4").reshape(-1, 7)
    o, d, tmax = np.ascontiguousarray(r[:, 0:3]), np.ascontiguousarray(r[:, 3:6]), np.ascontiguousarray(r[:, 6])
    t = time.perf_counter()
    es = rtcs.EmbreeScene()
    TriangleMesh(es, tris)
    es.run(o[:1], d[:1], dists=tmax[:1], query="OCCLUDED")  # commit/build
    e_build = (time.perf_counter() - t) * 1e3
    e1 = e2 = 0.0
    half = len(r) // 2
    for _ in range(repeat):
        t = time.perf_counter()
        occ = np.asarray(es.run(o, d, dists=tmax.copy(), query="OCCLUDED"))
        e1 = max(e1, len(r) / (time.perf_counter() - t))
        with ThreadPoolExecutor(2) as ex:
            t = time.perf_counter()
            list(ex.map(lambda s: es.run(o[s], d[s], dists=tmax[s].copy(), query="OCCLUDED"), [slice(0, half), slice(half, None)]))
            e2 = max(e2, len(r) / (time.perf_counter() - t))
    rates, hits, build = ours(scene, rays_path, 2, batch)
    for _ in range(repeat - 1):
        more, _, b2 = ours(scene, rays_path, 2, batch)
        rates = {k: max(v, more.get(k, 0.0)) for k, v in rates.items()}
        build = min(build, b2)
    mine = np.fromfile(str(rays_path) + ".hits", dtype=np.uint8).astype(bool)
    theirs = np.asarray(occ) != -1  # embreex: 0 = occluded, -1 = not
    differ = int(np.count_nonzero(mine != theirs))
    rows.append((scene, len(tris), e1, rates[1], e2, rates.get(2, float("nan")), differ, hits, e_build, build))

print(f"radiosity casting {'in batches (--batch)' if batch else 'one ray at a time'}; Embree one ray at a time (rtcOccluded1)\n")
print(f"| scene | triangles | Embree 1 thread | radiosity 1 thread | ratio | Embree 2 threads | radiosity 2 threads | ratio | rays answered differently | build ms Embree / radiosity |")
print("|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|")
for s, n, e1, r1, e2, r2, eh, h, eb, b in rows:
    print(f"| {s} | {n:,} | {e1/1e6:.2f}M | {r1/1e6:.2f}M | {r1/e1:.2f} | {e2/1e6:.2f}M | {r2/1e6:.2f}M | {r2/e2:.2f} | {eh:,} of {n_rays:,} | {eb:.0f} / {b:.0f} |")
