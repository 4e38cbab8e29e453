#!/usr/bin/env python3
"""Luminaires against Mitsuba 3: point and spot lights rendered by radiosity and by an
independent path tracer on the same scenes.

For each scene of SCENES (below, each with the reason it is in the set; luminaires only, no
emitting surface) this script

1. writes the scene: the OBJ + MTL (the furnished room of scenes/suite with its ceiling
   panels switched off -- Ke removed, Kd 0.8 like the ceiling -- or a small gallery generated
   with scripts/gen_scenes.py's helpers), our luminaire file (lights.json: candela, colour
   normalized to CIE Y = 1 by the reader) and the same scene as Mitsuba 3 XML (scene.xml:
   per-material OBJ shapes, and `point` / `spot` emitters with intensity = cd / 683 x colour /
   Y(colour) in W/sr, a spot's to_world a lookat from its position to its aim point), which
   radiosity's Mitsuba reader reads for the "pathtrace, Mitsuba XML" row;
2. renders the reference with Mitsuba 3 (llvm_ad_rgb `path`, max_depth -1, multijitter
   sampler, box-filtered pixels; the dict of scripts/mitsuba_scene.py plus the emitters) as two
   independent halves, whose difference measures the reference's own noise;
3. renders the scene with radiosity: the defaults (final gather display), `--display smooth`,
   `--display pathtrace --spp 256` (our own path tracer: it separates scene-conversion errors,
   shared by all our rows, from solver errors), and the same path tracer on scene.xml (the
   Mitsuba reader's conversion of the emitters; with the same seed its image is compared with
   the one from OBJ + lights.json directly, which leaves only the conversion), each timed as a
   whole command;
4. compares each image with the reference as scripts/generalization.py does (its helpers are
   imported): `radiosity compare IMAGE mts-a.exr --noise mts-b.exr` for the per-pixel relative
   RMSE with the reference's noise subtracted and the image mean's bias, and the same
   noise-subtracted measure after averaging 8 x 8 blocks;
5. prints the tables (and writes them as markdown with --markdown FILE).

Spot falloff. radiosity's spot is 1 inside `inner_angle`, 0 beyond `outer_angle` and a
smoothstep in cos(theta) between (pbrt's); Mitsuba's `spot` ramps linearly in the angle from
`cutoff_angle` to `beam_width`. With inner = outer (cutoff_angle = beam_width) both are the same
hard-edged cone: the `room-spots` scene. The `gallery-soft-spots` scene has soft edges; its
reference is Mitsuba with a hard cone at the outer angle times a projection `texture` that
holds radiosity's smoothstep (Mitsuba's spot multiplies its falloff by the texture looked up at
u, v = 1/2 + x / (2 z tan(cutoff))), so that the comparison checks radiosity's falloff and not
the difference of the models; the row "Mitsuba's own falloff" is Mitsuba's native linear ramp
between the same angles, against that reference: what the difference of the models does to the
image (the XML row of that scene reads the native spot, which radiosity's reader turns into its
smoothstep with a warning).

    /work/venv-mitsuba/bin/python scripts/luminaire_compare.py [--scenes a,b] \\
        [--cache /tmp/radiosity-luminaires] [--markdown table.md] [--table-only]

The binary is target/release/radiosity unless the environment variable RADIOSITY names
another. The scenes and the Mitsuba references are cached in --cache, keyed by a hash of the
scene (geometry, lights, size, spp); our renders are redone each run. On the 2-core machine the
whole run takes about 5 minutes (306 s for the table in docs/measured-light.md), most of it
the Mitsuba references.
"""
import argparse, hashlib, json, math, os, pathlib, shutil, sys, time
import numpy as np

ROOT = pathlib.Path(__file__).resolve().parent.parent
os.environ.setdefault("RADIOSITY", str(ROOT / "target" / "release" / "radiosity"))
sys.path.insert(0, str(ROOT / "scripts"))
import generalization as gen   # noqa: E402  (exe, render, compare, load_exr, write_exr, blocks, noisy_error, ...)
import gen_scenes              # noqa: E402  (Mesh, room_shell, table, chair)

LUMENS_PER_WATT = 683.0
Y_WEIGHTS = np.array([0.2126, 0.7152, 0.0722])
SIZE = (128, 96)
OUR_PT_SPP = 256
FURNISHED = "scenes/suite/furnished-room"

# Lights in radiosity's luminaire-file format (intensity in candela; colour relative, the
# reader normalizes it to CIE Y = 1). mts_spp: Mitsuba spp per half.
SCENES = [
    dict(name="room-points", base="furnished", mts_spp=2048,
         reason="the furnished room (tables, chairs, shelves, boxes) lit by three isotropic point lights: "
                "over a table at 2.5 m, mid-room at 1.8 m (warm), 0.25 m from the left wall at 1.6 m (a hot spot)",
         lights=[
             dict(name="over-table", type="point", position=[2.0, 2.5, 1.9], intensity=150.0),
             dict(name="mid-room", type="point", position=[5.4, 1.8, 4.0], intensity=100.0, color=[1.0, 0.85, 0.7]),
             dict(name="near-wall", type="point", position=[0.25, 1.6, 3.0], intensity=60.0),
         ]),
    dict(name="room-spots", base="furnished", mts_spp=2048,
         reason="the same room lit only by three hard-edged coloured spots (inner = outer half-angle): "
                "one on the floor, two on walls at a slant; the rest of the room is lit indirectly",
         lights=[
             dict(name="floor-warm", type="spot", position=[3.4, 2.95, 2.6], aim=[3.6, 0.0, 2.9],
                  inner_angle=22.0, outer_angle=22.0, intensity=800.0, color=[1.0, 0.75, 0.45]),
             dict(name="back-wall-blue", type="spot", position=[3.0, 2.6, 2.4], aim=[2.6, 1.5, 0.0],
                  inner_angle=14.0, outer_angle=14.0, intensity=1500.0, color=[0.45, 0.65, 1.0]),
             dict(name="left-wall-green", type="spot", position=[1.5, 2.7, 3.2], aim=[0.0, 1.3, 2.6],
                  inner_angle=18.0, outer_angle=18.0, intensity=700.0, color=[0.5, 1.0, 0.55]),
         ]),
    dict(name="gallery-soft-spots", base="gallery", mts_spp=2048, native_spp=512,
         reason="a small gallery (5 x 3 x 4 m, a plinth, a bench) lit by two soft-edged spots (inner 15, outer 35 "
                "and 10 / 25 degrees) and a dim point light: the smoothstep falloff, against Mitsuba with it as a projection texture",
         lights=[
             dict(name="floor-soft", type="spot", position=[2.0, 2.9, 2.2], aim=[2.4, 0.0, 2.0],
                  inner_angle=15.0, outer_angle=35.0, intensity=600.0, color=[1.0, 0.9, 0.75]),
             dict(name="wall-soft", type="spot", position=[3.6, 2.8, 2.6], aim=[4.2, 1.4, 0.0],
                  inner_angle=10.0, outer_angle=25.0, intensity=900.0, color=[0.8, 0.9, 1.0]),
             dict(name="fill", type="point", position=[4.4, 2.6, 3.6], intensity=20.0),
         ]),
]
TEXTURE_RES = 1024     # the soft spots' projection textures (bilinear)


def log(s):
    print(s, file=sys.stderr, flush=True)


# ---- scenes ----

def write_furnished(d):
    """The furnished room with its ceiling panels switched off: the OBJ as is, the MTL with
    the panel's Ke removed and its Kd the ceiling's 0.8 (a fitting that does not emit)."""
    obj = (ROOT / f"{FURNISHED}.obj").read_text().replace("mtllib furnished-room.mtl", "mtllib room.mtl")
    mtl = (ROOT / f"{FURNISHED}.mtl").read_text()
    assert "Kd 0 0 0\nKe 30 29 26" in mtl, "the furnished room's panel material changed"
    mtl = mtl.replace("Kd 0 0 0\nKe 30 29 26", "Kd 0.8 0.8 0.8")
    assert "Ke" not in mtl.replace("Ke: emitted", "")
    (d / "room.obj").write_text(obj)
    (d / "room.mtl").write_text(mtl)
    return d / "room", json.loads((ROOT / f"{FURNISHED}.camera.json").read_text())


def write_gallery(d):
    """A 5 x 3 x 4 m room with a plinth and a bench (gen_scenes' conventions and checks)."""
    m = gen_scenes.Mesh()
    m.material("floor", (0.4, 0.38, 0.35))
    m.material("wall", (0.75, 0.75, 0.72))
    m.material("accent", (0.55, 0.6, 0.65))
    m.material("ceiling", (0.8, 0.8, 0.8))
    m.material("plinth", (0.7, 0.7, 0.7))
    m.material("wood", (0.5, 0.33, 0.18))
    gen_scenes.room_shell(m, 5.0, 3.0, 4.0, "end_wall", "accent")
    m.obj("plinth", "plinth", closed=None)
    m.box((2.2, 0, 1.8), (2.6, 1.0, 2.2), skip=("-y",))
    gen_scenes.table(m, "bench", 1.0, 2.8, 1.6, 0.4, h=0.45, mtl="wood")
    cam = {"eye": [4.7, 2.2, 3.8], "look_at": [2.0, 0.6, 1.2], "up": [0, 1, 0],
           "fov_y_deg": 60, "width": SIZE[0], "height": SIZE[1]}
    import contextlib, io
    with contextlib.redirect_stdout(io.StringIO()):   # Mesh.write prints a summary
        m.write(d, "gallery", cam)
    return d / "gallery", cam


def spot_frame_up(pos, aim):
    w = np.subtract(aim, pos, dtype=float)
    w /= np.linalg.norm(w)
    return [0.0, 0.0, 1.0] if abs(w[1]) > 0.9 else [0.0, 1.0, 0.0]


def watts_rgb(light):
    """The light's intensity as Mitsuba RGB in W/sr: candela / 683 times the colour at Y = 1."""
    c = np.array(light.get("color", [1.0, 1.0, 1.0]), float)
    return (light["intensity"] / LUMENS_PER_WATT * c / (Y_WEIGHTS @ c)).tolist()


def smoothstep_texture(path, outer_deg, inner_deg):
    """Radiosity's spot falloff as a Mitsuba spot projection texture for a hard cone at
    outer_deg: texel (u, v) looks along tan(theta) = 2 |(u, v) - 1/2| tan(outer)."""
    n = TEXTURE_RES
    c = (np.arange(n) + 0.5) / n - 0.5
    r = 2 * np.hypot(c[None, :], c[:, None])
    cos = 1 / np.sqrt(1 + (r * math.tan(math.radians(outer_deg))) ** 2)
    ci, co = math.cos(math.radians(inner_deg)), math.cos(math.radians(outer_deg))
    t = np.clip((cos - co) / (ci - co), 0, 1)
    f = t * t * (3 - 2 * t)
    gen.write_exr(path, np.repeat(f[..., None], 3, axis=2))


def mitsuba_emitters(lights, d, native=False):
    """Mitsuba emitter dicts; soft spots get the smoothstep texture unless `native`."""
    from mitsuba import ScalarTransform4f as T
    out = {}
    for l in lights:
        value = {"type": "rgb", "value": watts_rgb(l)}
        if l["type"] == "point":
            out[l["name"]] = {"type": "point", "position": l["position"], "intensity": value}
            continue
        assert l["type"] == "spot"
        e = {"type": "spot", "intensity": value,
             "to_world": T().look_at(origin=l["position"], target=l["aim"], up=spot_frame_up(l["position"], l["aim"])),
             "cutoff_angle": l["outer_angle"], "beam_width": l["inner_angle"]}
        if l["inner_angle"] < l["outer_angle"] and not native:
            tex = d / f"spot-{l['name']}.exr"
            smoothstep_texture(tex, l["outer_angle"], l["inner_angle"])
            e["beam_width"] = l["outer_angle"]
            e["texture"] = {"type": "bitmap", "filename": str(tex), "raw": True, "filter_type": "bilinear"}
        out[l["name"]] = e
    return out


def write_xml(d, shapes, lights):
    """The scene as Mitsuba 3 XML (per-material OBJ shapes copied into d/xml, the native point
    and spot emitters), for radiosity's Mitsuba reader."""
    x = d / "xml"
    x.mkdir(exist_ok=True)
    f3 = lambda v: ", ".join(f"{a:.9g}" for a in v)
    lines = ['<scene version="3.0.0">']
    for name, s in shapes.items():
        dst = x / f"{name}.obj"
        shutil.copyfile(s["filename"], dst)
        refl = s["bsdf"]["reflectance"]
        assert refl["type"] == "rgb", "textured materials are not written to the XML"
        lines += [f'  <shape type="obj" id="{name}">', f'    <string name="filename" value="{dst.name}"/>',
                  '    <boolean name="face_normals" value="true"/>',
                  f'    <bsdf type="diffuse"><rgb name="reflectance" value="{f3(refl["value"])}"/></bsdf>', '  </shape>']
    for l in lights:
        rgb = f3(watts_rgb(l))
        if l["type"] == "point":
            lines.append(f'  <emitter type="point" id="{l["name"]}"><point name="position" value="{f3(l["position"])}"/>'
                         f'<rgb name="intensity" value="{rgb}"/></emitter>')
        else:
            lines += [f'  <emitter type="spot" id="{l["name"]}">',
                      f'    <transform name="to_world"><lookat origin="{f3(l["position"])}" target="{f3(l["aim"])}" '
                      f'up="{f3(spot_frame_up(l["position"], l["aim"]))}"/></transform>',
                      f'    <rgb name="intensity" value="{rgb}"/>',
                      f'    <float name="cutoff_angle" value="{l["outer_angle"]:g}"/>'
                      f'<float name="beam_width" value="{l["inner_angle"]:g}"/>', '  </emitter>']
    lines.append("</scene>")
    (x / "scene.xml").write_text("\n".join(lines) + "\n")
    return x / "scene.xml"


def spot_flux_ratio(inner, outer, n=200000):
    """Flux of Mitsuba's linear-in-angle falloff over radiosity's smoothstep in cos(theta),
    the same axis intensity and angles."""
    th = (np.arange(n) + 0.5) / n * math.radians(outer)
    dth = math.radians(outer) / n
    ti, to = math.radians(inner), math.radians(outer)
    lin = np.where(th <= ti, 1.0, (to - th) / (to - ti))
    ci, co = math.cos(ti), math.cos(to)
    t = np.clip((np.cos(th) - co) / (ci - co), 0, 1)
    sm = t * t * (3 - 2 * t)
    return float(np.sum(lin * np.sin(th)) / np.sum(sm * np.sin(th)))


class Mitsuba(gen.Mitsuba):
    """generalization.Mitsuba (passes of at most PASS_SPP spp, timed) on a dict with emitters."""

    def __init__(self, d):
        self.scene = gen.mi.load_dict(d)
        np.array(gen.mi.render(self.scene, spp=1, seed=999))  # JIT warm-up, not timed


# ---- one scene ----

def prepare(scene, cache):
    key = hashlib.sha256(json.dumps([scene, SIZE, TEXTURE_RES, gen.mi.__version__,
                                     (ROOT / f"{FURNISHED}.obj").stat().st_size], sort_keys=True).encode()).hexdigest()[:10]
    d = cache / f"{scene['name']}-{SIZE[0]}x{SIZE[1]}-{key}"
    d.mkdir(parents=True, exist_ok=True)
    stem, cam = (write_furnished if scene["base"] == "furnished" else write_gallery)(d)
    cam = dict(cam, width=SIZE[0], height=SIZE[1])
    (d / "camera.json").write_text(json.dumps(cam))
    (d / "lights.json").write_text(json.dumps(scene["lights"], indent=1))
    import mitsuba_scene
    base = mitsuba_scene.load(stem, cam, 1, sampler="multijitter")
    shapes = {k: v for k, v in base.items() if isinstance(v, dict) and v.get("type") == "obj"}
    assert not any("emitter" in s for s in shapes.values()), "an emitting surface is left"
    xml = write_xml(d, shapes, scene["lights"])
    return d, stem, cam, base, xml


def run_scene(scene, cache):
    d, stem, cam, base, xml = prepare(scene, cache)
    log(f"{scene['name']} ({SIZE[0]}x{SIZE[1]}): {scene['reason']}")
    m = Mitsuba(dict(base, **mitsuba_emitters(scene["lights"], d)))
    ref = gen.mitsuba_reference(m, scene["mts_spp"], d, log)
    del m
    ref_a, ref_b = d / "mts-a.exr", d / "mts-b.exr"
    a, b = gen.load_exr(ref_a), gen.load_exr(ref_b)
    ba, bb = gen.blocks(a), gen.blocks(b)
    lum = lambda x: float(gen.luminance(x).mean())
    ref["mean_noise"] = abs(lum(a) - lum(b)) / (lum(a) + lum(b))   # half the halves' difference / mean
    ref["mean"] = (lum(a) + lum(b)) / 2
    rows = []
    wd = d / "runs"
    shutil.rmtree(wd, ignore_errors=True)
    wd.mkdir()
    sc = dict(name=scene["name"], files=[str(stem) + ".obj"], camera=str(d / "camera.json"))
    lum_args = ["--luminaires", str(d / "lights.json")]
    runs = [("default", sc, lum_args), ("smooth", sc, lum_args + ["--display", "smooth"]),
            (f"pathtrace {OUR_PT_SPP} spp", sc, lum_args + ["--display", "pathtrace", "--spp", str(OUR_PT_SPP)]),
            (f"pathtrace {OUR_PT_SPP} spp, Mitsuba XML", dict(sc, files=[str(xml)]),
             ["--display", "pathtrace", "--spp", str(OUR_PT_SPP)])]
    for disp, s, extra in runs:
        out = wd / (disp.split()[0] + ("-xml" if "XML" in disp else ""))
        exr, wall, report = gen.render(s, SIZE, out, extra, log)
        c = gen.compare(exr, ref_a, ref_b, diff=wd / f"{out.name}-diff.png")
        img = gen.load_exr(exr)
        blk = gen.noisy_error(gen.blocks(img), ba, bb)[0]
        rows.append(dict(scene=scene["name"], display=disp, bias=c["mean_bias"], blocks=blk, pixel=c["relative_rmse"],
                         resolution=c["resolution"], wall=wall, warnings=len(report.get("warnings") or []),
                         patches=report.get("patches")))
        log(f"  {disp}: {wall:.1f} s, mean {100 * c['mean_bias']:+.2f} %, 8x8 blocks {100 * blk:.2f} %, per pixel "
            f"{100 * c['relative_rmse']:.2f} % (resolution {100 * c['resolution']:.2f} %)")
    # The same path tracer and seed on both inputs: what is left is the conversion of the
    # emitters (and the scene) by the Mitsuba reader.
    pt, ptx = [next((wd / n).glob("*.exr")) for n in ("pathtrace", "pathtrace-xml")]
    i, j = gen.load_exr(ptx), gen.load_exr(pt)
    x = dict(relative_rmse=math.sqrt(np.sum((i - j) ** 2) / np.sum(j ** 2)), mean_bias=lum(i) / lum(j) - 1)
    refrow = dict(scene=scene["name"], reason=scene["reason"], mts=ref, lights=scene["lights"],
                  xml_vs_json=dict(rmse=x["relative_rmse"], bias=x["mean_bias"]))
    log(f"  path tracer, scene.xml against OBJ + lights.json: relative RMSE {100 * x['relative_rmse']:.3f} %, "
        f"mean {100 * x['mean_bias']:+.4f} %")
    soft = [l for l in scene["lights"] if l["type"] == "spot" and l["inner_angle"] < l["outer_angle"]]
    if soft:
        # Mitsuba's own falloff (linear in the angle) between the same angles, two halves.
        nd = d / "native"
        nd.mkdir(exist_ok=True)
        m = Mitsuba(dict(base, **mitsuba_emitters(scene["lights"], d, native=True)))
        nref = gen.mitsuba_reference(m, scene["native_spp"], nd, log)
        del m
        na, nb = gen.load_exr(nd / "mts-a.exr"), gen.load_exr(nd / "mts-b.exr")
        rows.append(dict(scene=scene["name"], display="Mitsuba's own spot falloff (linear in angle)",
                         bias=lum((na + nb) / 2) / ref["mean"] - 1, blocks=gen.two_noisy(gen.blocks(na), gen.blocks(nb), ba, bb),
                         pixel=gen.two_noisy(na, nb, a, b), resolution=0.0, wall=nref["seconds"], warnings=0, patches=None))
        refrow["flux_ratio"] = {l["name"]: spot_flux_ratio(l["inner_angle"], l["outer_angle"]) for l in soft}
        log(f"  Mitsuba native falloff: mean {100 * rows[-1]['bias']:+.2f} %; flux linear / smoothstep "
            + ", ".join(f"{k} {v:.4f}" for k, v in refrow["flux_ratio"].items()))
    return rows, refrow


def write_tables(rows, refs, total, binary, markdown):
    pct = lambda x: f"{100 * x:.2f} %"
    lines = []
    for r in refs:
        m = r["mts"]
        lines += [f"**{r['scene']}** ({SIZE[0]}x{SIZE[1]}): {r['reason']}. Reference: Mitsuba {gen.mi.__version__} "
                  f"(llvm_ad_rgb path tracer), 2 x {m['spp']} spp, {m['seconds']:.0f} s; its noise per pixel "
                  f"{pct(m['noise'])}, 8x8 blocks {pct(m['noise_blocks'])}, image mean {pct(m['mean_noise'])}.", "",
                  "| display | image mean bias | 8x8-block relative error | per-pixel relative RMSE | wall s |",
                  "|---|---:|---:|---:|---:|"]
        for o in rows:
            if o["scene"] != r["scene"]:
                continue
            px = pct(o["pixel"]) if o["pixel"] > o["resolution"] else f"< {pct(o['resolution'])}"
            lines.append(f"| {o['display']} | {100 * o['bias']:+.2f} % | {pct(o['blocks'])} | {px} | {o['wall']:.1f} |")
        x = r["xml_vs_json"]
        lines += ["", f"Our path tracer on scene.xml (the Mitsuba reader) against the same on OBJ + lights.json, the same "
                  f"seed: relative RMSE {100 * x['rmse']:.3f} %, image mean {100 * x['bias']:+.4f} %."]
        if r.get("flux_ratio"):
            lines += ["", "Flux of Mitsuba's linear falloff over radiosity's smoothstep (same axis intensity and angles): "
                      + ", ".join(f"{k} {v:.3f}" for k, v in r["flux_ratio"].items()) + "."]
        lines.append("")
    lines.append(f"Binary: `{binary}`; whole run {total:.0f} s.")
    table = "\n".join(lines)
    print(table)
    if markdown:
        pathlib.Path(markdown).write_text(table + "\n")


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--scenes", help="comma-separated names (default: all): " + ",".join(s["name"] for s in SCENES))
    ap.add_argument("--cache", default="/tmp/radiosity-luminaires", help="scenes and references (default %(default)s)")
    ap.add_argument("--markdown", help="also write the tables as markdown to this file")
    ap.add_argument("--mts-spp", type=int, help="Mitsuba spp per half for every scene (a quick check; default: each scene's)")
    ap.add_argument("--table-only", action="store_true", help="print the tables of the last run (CACHE/results.json) again")
    args = ap.parse_args()
    gen.init_mitsuba(True)
    if not gen.HAVE_LLVM:
        sys.exit("needs Mitsuba's llvm_ad_rgb variant (libLLVM)")
    cache = pathlib.Path(args.cache)
    if args.table_only:
        r = json.load(open(cache / "results.json"))
        return write_tables(r["rows"], r["refs"], r["total_s"], r["binary"], args.markdown)
    names = args.scenes.split(",") if args.scenes else [s["name"] for s in SCENES]
    unknown = set(names) - {s["name"] for s in SCENES}
    if unknown:
        sys.exit(f"unknown scenes: {', '.join(sorted(unknown))}")
    cache.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    rows, refs = [], []
    for scene in [s for s in SCENES if s["name"] in names]:
        if args.mts_spp:
            scene = dict(scene, mts_spp=args.mts_spp, native_spp=min(args.mts_spp, scene.get("native_spp", 0)))
        r, ref = run_scene(scene, cache)
        rows += r
        refs.append(ref)
    total = time.perf_counter() - t0
    json.dump(dict(rows=rows, refs=refs, total_s=total, binary=gen.exe()), open(cache / "results.json", "w"), indent=1)
    write_tables(rows, refs, total, gen.exe(), args.markdown)


if __name__ == "__main__":
    main()
