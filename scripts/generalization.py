#!/usr/bin/env python3
"""Generalization suite: the renderer's defaults judged on scenes nobody tuned them for.

For each scene of SUITE (below, each with the reason it is in the suite) this script

1. builds the reference if it is not in the cache: the built-in path tracer
   (`radiosity render --display pathtrace`) as two independent halves (seeds 1001 and 1002,
   REF_SPP samples per pixel each), whose difference measures the reference's own noise;
   for the scenes marked `mitsuba`, also a Mitsuba 3 reference made the same way (two halves),
   as an independent check of the path tracer and the scene conversion;
2. runs `radiosity render SCENE --camera CAM --width W --height H` with the defaults (final
   gather) and with `--display smooth`, timing the whole command;
3. compares each image with the reference: `radiosity compare IMAGE half-a.exr --noise
   half-b.exr` gives the per-pixel relative RMSE with the reference's noise subtracted (and
   the smallest error it can resolve) and the image mean's bias; the 8 x 8-block relative
   error (the same noise-subtracted measure after averaging 8 x 8 blocks, where most noise is
   gone and the systematic error stays) is computed here, as scripts/block_compare.py does;
4. where Mitsuba is available for the scene: Mitsuba at 1, 2, 4, ... spp, each timed (its
   render only, after a warm-up) and measured against the same reference the same way, and the
   time Mitsuba needs for our per-pixel error (log-log interpolation; beyond the ladder,
   extrapolated with error ~ 1/sqrt(time)), as scripts/equal_error.py does;
5. with --seeds N, renders each display again with seeds 2..N (image only, `--group-points
   0`) and reports the image mean's bias over the N seeds: its mean, its standard deviation
   from seed to seed and the worst seed (a scene whose light comes through a gap moves by
   several per cent from seed to seed, so one seed's mean says little there);
6. prints the table (and writes it as markdown with --markdown FILE). The renders, their
   logs and false-colour differences against the reference (`radiosity compare --diff`: red
   brighter, blue darker, saturating at 20 %) stay in CACHE/runs/SCENE-WxH/.

Needs numpy and mitsuba (EXR reading uses mitsuba's Bitmap, the Mitsuba columns its llvm
variant; without libLLVM the script says so and leaves those columns out), so run it with the
venv made by

    python3 -m venv .venv-mitsuba && .venv-mitsuba/bin/pip install mitsuba numpy
    apt-get install libllvm19           # for mitsuba's llvm_ad_rgb variant (Debian 12)

    .venv-mitsuba/bin/python scripts/generalization.py [--scenes a,b] [--quick] \
        [--cache /tmp/radiosity-suite] [--markdown table.md] [--no-mitsuba] [--seeds N]

The binary is target/release/radiosity of /work/main unless the environment variable
RADIOSITY names another. References are cached outside the repository (--cache, default
/tmp/radiosity-suite), keyed by scene, image size and spp; they do not depend on the binary
(delete the cache when the path tracer changes). --quick renders at half the width and height
(a quarter of the time per reference at the same per-pixel noise). Paths in SUITE are relative
to the repository root; the third-party scenes are read from ../shared/scenes (unedited).
"""
import argparse, json, math, os, pathlib, subprocess, sys, time
import numpy as np

ROOT = pathlib.Path(__file__).resolve().parent.parent
SHARED = "../shared/scenes"

# name, scene files, camera, size, the reference's spp per half (built-in path tracer; a
# square, as the renderer stratifies s x s samples per pixel), Mitsuba: the OBJ stem it reads
# (OBJ + MTL, no textures) and its reference spp per half. The spp are chosen so that one
# reference (both halves) takes at most about 5-6 minutes on the 2-core machine shared with
# other work (about 2 minutes on an idle one).
SUITE = [
    dict(name="hall-240", files=[f"{SHARED}/hall-240/hall.obj"], camera=f"{SHARED}/hall-240/camera.json",
         size=(192, 128), ref_spp=1600,
         reason="many emitters (18 ceiling panels) and occluders (240 boxes, some floating), coloured walls"),
    dict(name="veach-door", files=[f"{SHARED}/veach-door/scene.xml"], camera="scenes/suite/veach-door.camera.json",
         size=(192, 108), ref_spp=576,
         reason="all light through a door gap from the next room (textured, Mitsuba XML)"),
    dict(name="sibenik", files=[f"{SHARED}/sibenik/{p.name}" for p in sorted((ROOT / SHARED / "sibenik").glob("*.obj"))]
         + ["scenes/sibenik-nave-light.obj"],
         camera="scenes/sibenik.camera.json", size=(192, 120), ref_spp=256,
         reason="a real textured interior (75k triangles), one panel light in the nave, tall vaults"),
    dict(name="window-office", files=["scenes/suite/window-office.obj"], camera="scenes/suite/window-office.camera.json",
         size=(160, 120), ref_spp=1024, mitsuba="scenes/suite/window-office", mitsuba_spp=1024,
         reason="daylight through two windows in a thick wall from a sky panel outside: the room lit mostly indirectly"),
    dict(name="furnished-room", files=["scenes/suite/furnished-room.obj"], camera="scenes/suite/furnished-room.camera.json",
         size=(160, 120), ref_spp=729, mitsuba="scenes/suite/furnished-room", mitsuba_spp=1024,
         reason="thin features and contacts: tables on 4 cm legs, chairs, boxes on the floor, shelves with books"),
    dict(name="city-block", files=["scenes/suite/city-block.obj"], camera="scenes/suite/city-block.camera.json",
         size=(160, 120), ref_spp=1024, mitsuba="scenes/suite/city-block", mitsuba_spp=1024,
         reason="an open scene: buildings under a sky panel and a sun-like emitter, a quarter of the light escapes"),
    dict(name="bright-cube", files=["scenes/suite/bright-cube.obj"], camera="scenes/suite/bright-cube.camera.json",
         size=(160, 120), ref_spp=676, mitsuba="scenes/suite/bright-cube", mitsuba_spp=1024,
         reason="one tiny, very bright emitter: an 8 cm cube of radiance 16,000 lighting a room"),
]
DISPLAYS = [("default", []), ("smooth", ["--display", "smooth"])]
PASS_SPP = 64          # Mitsuba renders in passes of at most this many spp (memory of the llvm wavefront)


def exe():
    return os.environ.get("RADIOSITY", "/work/main/target/release/radiosity")


mi = None
HAVE_LLVM = False


def init_mitsuba(want_llvm):
    global mi, HAVE_LLVM
    import mitsuba
    mi = mitsuba
    if want_llvm:
        try:
            mi.set_variant("llvm_ad_rgb")
            HAVE_LLVM = True
            return
        except Exception as e:  # no libLLVM: EXR reading still works in scalar_rgb
            print(f"mitsuba llvm_ad_rgb unavailable ({e}); Mitsuba columns left out", file=sys.stderr)
    mi.set_variant("scalar_rgb")


def load_exr(path):
    return np.array(mi.Bitmap(str(path)), dtype=np.float64)[..., :3]


def write_exr(path, img):
    mi.Bitmap(np.ascontiguousarray(img, dtype=np.float32), mi.Bitmap.PixelFormat.RGB).write(str(path))


def luminance(x):
    return 0.2126 * x[..., 0] + 0.7152 * x[..., 1] + 0.0722 * x[..., 2]


def blocks(x, k=8):
    h, w = x.shape[0] // k * k, x.shape[1] // k * k
    return x[:h, :w].reshape(h // k, k, w // k, k, 3).mean(axis=(1, 3))


def noisy_error(img, a, b):
    """Relative RMSE of img against the mean of the independent halves a, b with the
    reference's noise subtracted (as `radiosity compare --noise`); also the reference's noise."""
    r = (a + b) / 2
    noise = np.sum((a - b) ** 2) / 4
    norm = max(np.sum(r ** 2) - noise, 1e-300)
    se = np.sum((img - r) ** 2) - noise
    return math.sqrt(max(se, 0) / norm), math.sqrt(noise / norm)


def two_noisy(a1, a2, b1, b2):
    """Relative RMSE between two noisy references (each as two halves), both noises subtracted."""
    ra, rb = (a1 + a2) / 2, (b1 + b2) / 2
    na, nb = np.sum((a1 - a2) ** 2) / 4, np.sum((b1 - b2) ** 2) / 4
    norm = max(np.sum(rb ** 2) - nb, 1e-300)
    return math.sqrt(max(np.sum((ra - rb) ** 2) - na - nb, 0) / norm)


WARNED = {}


def render(scene, size, out, extra, log):
    cmd = [exe(), "render", *scene["files"], "--camera", scene["camera"], "--width", str(size[0]),
           "--height", str(size[1]), "--out", str(out), *extra]
    t = time.perf_counter()
    p = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True)
    wall = time.perf_counter() - t
    (out.parent / f"{out.name}.log").write_text(" ".join(cmd) + "\n" + p.stdout + p.stderr)
    if p.returncode != 0:
        sys.exit(f"failed ({p.returncode}): {' '.join(cmd)}\n{p.stderr[-2000:]}")
    exrs = [f for f in out.glob("*.exr") if "-view" not in f.name]
    assert len(exrs) == 1, exrs
    report = json.load(open(exrs[0].with_suffix(".json")))
    w = report.get("warnings") or []
    if w and not WARNED.get(scene["name"]):
        WARNED[scene["name"]] = True
        log(f"  {len(w)} warnings (all in the report in {out}), first: {w[0][:160]}")
    return exrs[0], wall, report


def compare(image, half_a, half_b, diff=None):
    cmd = [exe(), "compare", str(image), str(half_a), "--noise", str(half_b)]
    if diff:
        cmd += ["--diff", str(diff)]
    p = subprocess.run(cmd, capture_output=True, text=True, check=True)
    return json.loads([l for l in p.stdout.splitlines() if l.startswith("{")][-1])


def pt_reference(scene, size, spp, d, log):
    """Two halves from the built-in path tracer, cached in d (each half on its own, so that an
    interrupted run keeps the half it finished)."""
    d.mkdir(parents=True, exist_ok=True)
    seconds = 0.0
    for half, seed in (("a", 1001), ("b", 1002)):
        meta_path = d / f"pt-{half}.json"
        if meta_path.exists() and (d / f"pt-{half}.exr").exists():
            meta = json.load(open(meta_path))
            if meta["spp"] == spp:
                seconds += meta["seconds"]
                continue
        log(f"  reference: built-in path tracer, {spp} spp, seed {seed} ...")
        exr, wall, _ = render(scene, size, d / f"pt-{half}", ["--display", "pathtrace", "--spp", str(spp),
                                                                "--seed", str(seed), "--group-points", "0"], log)
        (d / f"pt-{half}.exr").write_bytes(exr.read_bytes())
        json.dump({"spp": spp, "seed": seed, "seconds": wall, "binary": exe()}, open(meta_path, "w"))
        seconds += wall
    a, b = load_exr(d / "pt-a.exr"), load_exr(d / "pt-b.exr")
    return {"spp": spp, "seconds": seconds,
            "noise": noisy_error((a + b) / 2, a, b)[1],
            "noise_blocks": noisy_error(blocks((a + b) / 2), blocks(a), blocks(b))[1]}


class Mitsuba:
    def __init__(self, scene, size):
        sys.path.insert(0, str(ROOT / "scripts"))
        import mitsuba_scene
        cam = json.load(open(ROOT / scene["camera"]))
        cam["width"], cam["height"] = size
        self.scene = mi.load_dict(mitsuba_scene.load(ROOT / scene["mitsuba"], cam, 1))
        np.array(mi.render(self.scene, spp=1, seed=999))  # JIT warm-up, not timed

    def render(self, spp, seed):
        """Mean of passes of at most PASS_SPP spp (seeds seed, seed + 1, ...) and the time."""
        acc, done, t = None, 0, time.perf_counter()
        while done < spp:
            n = min(PASS_SPP, spp - done)
            img = np.array(mi.render(self.scene, spp=n, seed=seed + done // PASS_SPP), dtype=np.float64)[..., :3]
            acc = img * n if acc is None else acc + img * n
            done += n
        return acc / spp, time.perf_counter() - t


def mitsuba_reference(m, spp, d, log):
    meta_path = d / "mitsuba.json"
    if meta_path.exists():
        meta = json.load(open(meta_path))
        if meta["spp"] == spp and (d / "mts-a.exr").exists() and (d / "mts-b.exr").exists():
            return meta
    seconds = 0.0
    for half, seed in (("a", 200000), ("b", 300000)):
        log(f"  reference: Mitsuba 3, {spp} spp, seeds from {seed} ...")
        img, t = m.render(spp, seed)
        write_exr(d / f"mts-{half}.exr", img)
        seconds += t
    a, b = load_exr(d / "mts-a.exr"), load_exr(d / "mts-b.exr")
    meta = {"spp": spp, "seconds": seconds, "noise": noisy_error((a + b) / 2, a, b)[1],
            "noise_blocks": noisy_error(blocks((a + b) / 2), blocks(a), blocks(b))[1]}
    json.dump(meta, open(meta_path, "w"))
    return meta


def mitsuba_ladder(m, target, ref_a, ref_b, max_spp, work, log):
    """Mitsuba at 1, 2, 4, ... spp until its per-pixel error is below `target` (or max_spp):
    [(spp, seconds, error)], the error measured like ours (compare with the halves)."""
    ladder, spp = [], 1
    while spp <= max_spp:
        img, t = m.render(spp, 1000 * spp)
        path = work / f"mitsuba-{spp}.exr"
        write_exr(path, img)
        c = compare(path, ref_a, ref_b)
        ladder.append((spp, t, c["relative_rmse"]))
        log(f"  mitsuba {spp} spp: {t:.2f} s, relative RMSE {100 * c['relative_rmse']:.2f} %")
        if c["relative_rmse"] < 0.8 * target or c["relative_rmse"] <= c["resolution"]:
            break
        spp *= 2
    return ladder


def time_at(ladder, err):
    """Mitsuba's time to a per-pixel error: log-log interpolation over the ladder, or
    extrapolated beyond it with error ~ 1/sqrt(time). (seconds, how)"""
    pts = sorted((e, t) for _, t, e in ladder if e > 0)
    if not pts:
        return None, ""
    if err >= pts[-1][0]:
        return pts[-1][1], " (at most)"
    if err < pts[0][0]:
        e0, t0 = pts[0]
        return t0 * (e0 / err) ** 2, " (extrapolated)"
    es, ts = np.log([e for e, _ in pts]), np.log([t for _, t in pts])
    return float(np.exp(np.interp(np.log(err), es, ts))), ""


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--scenes", help="comma-separated names (default: all): " + ",".join(s["name"] for s in SUITE))
    ap.add_argument("--quick", action="store_true", help="half the width and height")
    ap.add_argument("--cache", default="/tmp/radiosity-suite", help="reference cache (default %(default)s)")
    ap.add_argument("--markdown", help="also write the tables as markdown to this file")
    ap.add_argument("--no-mitsuba", action="store_true", help="leave out the Mitsuba references and timings")
    ap.add_argument("--max-mitsuba-spp", type=int, default=1024, help="top of the Mitsuba ladder (%(default)s)")
    ap.add_argument("--table-only", action="store_true", help="print the tables of the last run (CACHE/results.json) again")
    ap.add_argument("--seeds", type=int, default=1, help="also render seeds 2..N and report the image mean over the N seeds (%(default)s)")
    args = ap.parse_args()
    if args.seeds < 1:
        sys.exit("--seeds must be at least 1")
    if args.table_only:
        r = json.load(open(pathlib.Path(args.cache) / "results.json"))
        return write_tables(r["rows"], r["refs"], r["total_s"], r["binary"], args.markdown)
    init_mitsuba(not args.no_mitsuba)
    names = args.scenes.split(",") if args.scenes else [s["name"] for s in SUITE]
    unknown = set(names) - {s["name"] for s in SUITE}
    if unknown:
        sys.exit(f"unknown scenes: {', '.join(sorted(unknown))}")
    cache = pathlib.Path(args.cache)
    work = cache / "runs"
    log = lambda s: print(s, file=sys.stderr, flush=True)
    t_start = time.perf_counter()
    rows, refs = [], []
    for scene in [s for s in SUITE if s["name"] in names]:
        size = tuple(v // 2 for v in scene["size"]) if args.quick else scene["size"]
        key = f"{scene['name']}-{size[0]}x{size[1]}"
        log(f"{scene['name']} ({size[0]}x{size[1]}): {scene['reason']}")
        d = cache / key
        ref = pt_reference(scene, size, scene["ref_spp"], d, log)
        ref_a, ref_b = d / "pt-a.exr", d / "pt-b.exr"
        a, b = load_exr(ref_a), load_exr(ref_b)
        ba, bb = blocks(a), blocks(b)
        wd = work / key
        wd.mkdir(parents=True, exist_ok=True)
        ours = []
        for disp, extra in DISPLAYS:
            exr, wall, report = render(scene, size, wd / disp, extra, log)
            c = compare(exr, ref_a, ref_b, diff=wd / f"{disp}-diff.png")
            img = load_exr(exr)
            # The same image without the report's group means (final gather at 16 points per
            # group, which the image does not need): the time the picture alone takes.
            exr2, wall2, _ = render(scene, size, wd / f"{disp}-no-group-means", extra + ["--group-points", "0"], log)
            if not np.array_equal(load_exr(exr2), img):
                log("  note: the image differs with --group-points 0")
            blk = noisy_error(blocks(img), ba, bb)[0]
            # The image mean over further seeds (the first is the run above, seed 1).
            biases = [c["mean_bias"]]
            for seed in range(2, args.seeds + 1):
                exr_s, _, _ = render(scene, size, wd / f"{disp}-seed-{seed}", extra + ["--group-points", "0", "--seed", str(seed)], log)
                biases.append(compare(exr_s, ref_a, ref_b)["mean_bias"])
            ours.append(dict(scene=scene["name"], display=disp, bias=c["mean_bias"], blocks=blk,
                             pixel=c["relative_rmse"], resolution=c["resolution"], wall=wall, wall_image=wall2,
                             elements=report.get("patches"), seed_biases=biases))
            log(f"  {disp}: {wall:.1f} s ({wall2:.1f} s without group means), per pixel {100 * c['relative_rmse']:.2f} % (resolution "
                f"{100 * c['resolution']:.2f} %), 8x8 blocks {100 * blk:.2f} %, mean {100 * c['mean_bias']:+.2f} %"
                + (f"; over {len(biases)} seeds {seed_summary(biases)}" if len(biases) > 1 else ""))
        refrow = dict(scene=scene["name"], reason=scene["reason"], size=size, pt=ref, mts=None)
        if scene.get("mitsuba") and HAVE_LLVM:
            m = Mitsuba(scene, size)
            mref = mitsuba_reference(m, scene["mitsuba_spp"], d, log)
            ma, mb = load_exr(d / "mts-a.exr"), load_exr(d / "mts-b.exr")
            lum = lambda x: luminance(x).mean()
            mref = dict(mref, bias=lum((a + b) / 2) / lum((ma + mb) / 2) - 1,
                        blocks=two_noisy(ba, bb, blocks(ma), blocks(mb)), pixel=two_noisy(a, b, ma, mb))
            refrow["mts"] = mref
            target = min(o["pixel"] for o in ours)
            ladder = mitsuba_ladder(m, target, ref_a, ref_b, args.max_mitsuba_spp, wd, log)
            for o in ours:
                t, how = time_at(ladder, o["pixel"])
                o["mitsuba"], o["how"] = t, how
            refrow["ladder"] = ladder
        rows += ours
        refs.append(refrow)
    total = time.perf_counter() - t_start

    json.dump(dict(rows=rows, refs=refs, total_s=total, binary=exe()), open(cache / "results.json", "w"), indent=1)
    write_tables(rows, refs, total, exe(), args.markdown)


def seed_summary(biases):
    """The image mean's bias over seeds: mean, standard deviation from seed to seed, the worst."""
    m = sum(biases) / len(biases)
    sd = math.sqrt(sum((b - m) ** 2 for b in biases) / (len(biases) - 1))
    worst = max(biases, key=abs)
    return f"{100 * m:+.2f} % (sd {100 * sd:.2f} %, worst {100 * worst:+.2f} %)"


def write_tables(rows, refs, total, binary, markdown):
    pct = lambda x: f"{100 * x:.2f} %"
    seeds = max(len(o.get("seed_biases") or [0]) for o in rows) if rows else 1
    lines = ["| scene | display | image mean bias | 8x8-block relative error | per-pixel relative RMSE | wall s | wall s without group means | Mitsuba s to the same per-pixel error | Mitsuba / ours (whole / without group means) |",
             "|---|---|---:|---:|---:|---:|---:|---:|---:|"]
    if seeds > 1:
        lines[0] += f" image mean bias over {seeds} seeds |"
        lines[1] += "---:|"
    for o in rows:
        px = pct(o["pixel"]) if o["pixel"] > o["resolution"] else f"< {pct(o['resolution'])}"
        mt = f"{o['mitsuba']:.1f}{o['how']}" if o.get("mitsuba") else ""
        ratio = f"{o['mitsuba'] / o['wall']:.1f}x / {o['mitsuba'] / o['wall_image']:.1f}x" if o.get("mitsuba") else ""
        lines.append(f"| {o['scene']} | {o['display']} | {100 * o['bias']:+.2f} % | {pct(o['blocks'])} | {px} | {o['wall']:.1f} | {o['wall_image']:.1f} | {mt} | {ratio} |"
                     + (f" {seed_summary(o['seed_biases'])} |" if seeds > 1 else ""))
    lines += ["", "| scene | why it is in the suite | size | reference: path tracer spp (2 halves), s | its noise per pixel / 8x8 blocks | Mitsuba reference spp, s | its noise per pixel / 8x8 | path tracer vs Mitsuba: mean, 8x8 blocks |",
              "|---|---|---|---:|---:|---:|---:|---:|"]
    for r in refs:
        p, m = r["pt"], r["mts"]
        ms = (f"2 x {m['spp']}, {m['seconds']:.0f} | {pct(m['noise'])} / {pct(m['noise_blocks'])} | "
              f"{100 * m['bias']:+.2f} %, {pct(m['blocks'])}") if m else " | | "
        lines.append(f"| {r['scene']} | {r['reason']} | {r['size'][0]}x{r['size'][1]} | 2 x {p['spp']}, {p['seconds']:.0f} | "
                     f"{pct(p['noise'])} / {pct(p['noise_blocks'])} | {ms} |")
    ladders = [r for r in refs if r.get("ladder")]
    if ladders:
        lines += ["", "| scene | Mitsuba ladder: spp, render s, per-pixel relative RMSE |", "|---|---|"]
        for r in ladders:
            lines.append(f"| {r['scene']} | " + "; ".join(f"{s}: {t:.2f} s, {pct(e)}" for s, t, e in r["ladder"]) + " |")
    lines += ["", f"Binary: `{binary}`; whole run {total:.0f} s."]
    table = "\n".join(lines)
    print(table)
    if markdown:
        pathlib.Path(markdown).write_text(table + "\n")


if __name__ == "__main__":
    main()
