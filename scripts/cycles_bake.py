"""Bakes the lightmap of a `radiosity bench bake --dump` row with Blender's Cycles, on the
same page and UVs, and measures it on the same texels against the same path-traced reference.

Usage (Blender as a Python module: `pip install bpy==4.5.4`, Python 3.11):

    radiosity bench bake --scenes sponza --texel-sizes 1 --dump DUMP
    python scripts/cycles_bake.py DUMP/sponza-1m --samples 16,64,256 [--threads 2]

For each sample count it bakes Cycles' diffuse lighting (direct + indirect, colour off, i.e.
E / pi) of every mesh into a float image of the page's size on the glTF's TEXCOORD_1 (the
importer's last UV map), times the bake, and takes pi times the value at each dumped texel.
Materials become Lambertian as the radiosity solver sees them: every Principled BSDF is
replaced by a Diffuse BSDF of the same base colour (factor and texture) plus an Emission of
the same emissive colour and strength (radiance, as the solver reads glTF emission), on the
front of each face only (the back is black, as the solver's one-sided surfaces are); no world
light, 64 diffuse bounces, no clamping, no denoising.

Errors are those of `radiosity bench bake`: RMS over the texels of (value - reference) /
max(reference, floor) in luminance, with the reference's own noise taken out in quadrature.
Cycles' error falls as 1 / sqrt(samples); from the largest sample count it projects the
samples, and from the measured times (fitted as a + b * samples over the runs) the bake time,
that Cycles needs for the radiosity lightmap's error and for its gather's.

Cycles bakes a texel only where its centre lies inside a triangle (and the margin dilates
from those); the radiosity bake rasterizes conservatively, so charts smaller than a texel
get texels too. The table counts the sampled texels Cycles left empty where the reference
has light, and gives both bakers' errors on the texels Cycles did bake; the projection uses
those (every sampled texel where Cycles left none empty).

Texel values differ in one more way besides noise: Cycles averages each texel over its footprint
(random points inside the texel on the surface), while the reference and the radiosity bake
read the texel's sample point. Where the light varies inside a texel (shadow edges, contacts)
that difference is a floor under Cycles' error that more samples do not remove; the table
shows it as an error that stops falling.
"""

import argparse
import json
import math
import os
import sys
import time

import bpy
import numpy as np

LUMA = np.array([0.2126, 0.7152, 0.0722])


def lambertian(material, image):
    """Replaces a material's surface by Diffuse(base colour) + Emission(emissive), as the
    solver reads the glTF, and adds the bake's target image node as the active node."""
    nt = material.node_tree
    principled = [n for n in nt.nodes if n.type == "BSDF_PRINCIPLED"]
    out = next(n for n in nt.nodes if n.type == "OUTPUT_MATERIAL")
    diffuse = nt.nodes.new("ShaderNodeBsdfDiffuse")
    emission = nt.nodes.new("ShaderNodeEmission")
    emission.inputs["Strength"].default_value = 0.0
    if principled:
        p = principled[0]
        base = p.inputs["Base Color"]
        if base.links:
            nt.links.new(base.links[0].from_socket, diffuse.inputs["Color"])
        else:
            diffuse.inputs["Color"].default_value = base.default_value
        color = p.inputs["Emission Color"]
        if color.links:
            nt.links.new(color.links[0].from_socket, emission.inputs["Color"])
        else:
            emission.inputs["Color"].default_value = color.default_value
        emission.inputs["Strength"].default_value = p.inputs["Emission Strength"].default_value
    add = nt.nodes.new("ShaderNodeAddShader")
    nt.links.new(diffuse.outputs[0], add.inputs[0])
    nt.links.new(emission.outputs[0], add.inputs[1])
    # One-sided, as the solver's surfaces are: the back of a face neither emits nor reflects
    # (Cycles' surfaces do both on both sides; the Sibenik nave panel would light the vaults
    # above it as brightly as the nave below).
    black = nt.nodes.new("ShaderNodeBsdfDiffuse")
    black.inputs["Color"].default_value = (0.0, 0.0, 0.0, 1.0)
    geometry = nt.nodes.new("ShaderNodeNewGeometry")
    sided = nt.nodes.new("ShaderNodeMixShader")
    nt.links.new(geometry.outputs["Backfacing"], sided.inputs["Fac"])
    nt.links.new(add.outputs[0], sided.inputs[1])
    nt.links.new(black.outputs[0], sided.inputs[2])
    nt.links.new(sided.outputs[0], out.inputs["Surface"])
    target = nt.nodes.new("ShaderNodeTexImage")
    target.image = image
    nt.nodes.active = target


def rms_rel(got, want, floor):
    return float(np.sqrt(np.mean(((got - want) / np.maximum(want, floor)) ** 2)))


def net(e, reference):
    return math.sqrt(e * e - reference * reference) if e > reference else e


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("stem", help="DUMP/NAME-SIZEm (the .glb and .json of bench bake --dump)")
    ap.add_argument("--samples", default="16,64,256")
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--margin", type=int, default=2, help="texels of dilation (the bake's --padding)")
    ap.add_argument("--json", help="write the rows here too")
    a = ap.parse_args(sys.argv[sys.argv.index("--") + 1:] if "--" in sys.argv else sys.argv[1:])
    meta = json.load(open(a.stem + ".json"))
    W, H = meta["width"], meta["height"]
    xs = np.array([s["x"] for s in meta["samples"]])
    ys = np.array([s["y"] for s in meta["samples"]])
    r1 = np.array([s["reference"][0] for s in meta["samples"]])
    r2 = np.array([s["reference"][1] for s in meta["samples"]])
    ref = 0.5 * (r1 + r2)
    floor = meta["floor"]
    ref_rms = 0.5 * float(np.sqrt(np.mean(((r1 - r2) / np.maximum(ref, floor)) ** 2)))
    lm = np.array([s["lightmap"] for s in meta["samples"]])
    ga = np.array([s["gathered"] for s in meta["samples"]])
    lm_net = net(rms_rel(lm, ref, floor), ref_rms)
    ga_net = net(rms_rel(ga, ref, floor), ref_rms)

    bpy.ops.wm.read_factory_settings(use_empty=True)
    bpy.ops.import_scene.gltf(filepath=a.stem + ".glb")
    image = bpy.data.images.new("cycles-bake", W, H, float_buffer=True, alpha=False)
    for m in bpy.data.materials:
        if m.node_tree is not None:
            lambertian(m, image)
    meshes = [o for o in bpy.data.objects if o.type == "MESH"]
    for o in meshes:
        if not o.data.materials:
            m = bpy.data.materials.new("default")
            m.use_nodes = True
            lambertian(m, image)
            o.data.materials.append(m)
    sc = bpy.context.scene
    sc.render.engine = "CYCLES"
    sc.cycles.device = "CPU"
    sc.cycles.max_bounces = 64
    sc.cycles.diffuse_bounces = 64
    sc.cycles.use_denoising = False
    sc.cycles.use_adaptive_sampling = False
    sc.cycles.sample_clamp_direct = 0.0
    sc.cycles.sample_clamp_indirect = 0.0
    sc.render.threads_mode = "FIXED"
    sc.render.threads = a.threads
    sc.world = bpy.data.worlds.new("black")
    sc.world.color = (0.0, 0.0, 0.0)
    bpy.ops.object.select_all(action="DESELECT")
    for o in meshes:
        o.select_set(True)
        o.data.uv_layers.active = o.data.uv_layers[-1]
    bpy.context.view_layer.objects.active = meshes[0]

    rows = []
    for n in [int(s) for s in a.samples.split(",")]:
        sc.cycles.samples = n
        t = time.perf_counter()
        bpy.ops.object.bake(
            type="DIFFUSE",
            pass_filter={"DIRECT", "INDIRECT"},
            margin=a.margin,
            margin_type="EXTEND",
            use_clear=True,
            uv_layer=meshes[0].data.uv_layers[-1].name,
        )
        secs = time.perf_counter() - t
        # Blender's rows run from the bottom; the dump's from the top.
        px = np.array(image.pixels[:], dtype=np.float64).reshape(H, W, 4)[::-1, :, :3]
        got = math.pi * (px[ys, xs] @ LUMA)
        err = rms_rel(got, ref, floor)
        # Texels Cycles left empty (no texel centre inside a triangle of a chart smaller than
        # a texel, and not reached by the margin's dilation) where the reference has light.
        empty = (got == 0.0) & (ref > 0.0)
        if empty.any() and (~empty).any():
            keep = ~empty
            covered = {
                "texels": int(keep.sum()),
                "cycles": net(rms_rel(got[keep], ref[keep], floor), ref_rms),
                "lightmap": net(rms_rel(lm[keep], ref[keep], floor), ref_rms),
                "gather": net(rms_rel(ga[keep], ref[keep], floor), ref_rms),
            }
        else:
            covered = None
        if "DEBUG" in os.environ:  # the per-texel ratios and the worst texels
            q = got / np.maximum(ref, floor)
            print("ratios", np.round(np.sort(q), 3).tolist(), "worst", [(int(xs[i]), int(ys[i]), float(got[i]), float(ref[i])) for i in np.argsort(-abs(q - 1))[:8]], file=sys.stderr)
        rows.append({"samples": n, "bake_s": secs, "error": err, "error_net": net(err, ref_rms),
                     "empty": int(empty.sum()), "covered": covered})
        print(f"cycles {n} samples: {secs:.1f} s, error {100 * err:.2f} %", file=sys.stderr)
    # Time per sample from the runs (least squares a + b n), and the samples for an error.
    ns = np.array([r["samples"] for r in rows], dtype=float)
    ts = np.array([r["bake_s"] for r in rows])
    b, c0 = np.polyfit(ns, ts, 1) if len(rows) > 1 else (ts[0] / ns[0], 0.0)
    last = rows[-1]

    print(f"\n{a.stem}: {W} x {H}, {meta['texels']} texels, {len(xs)} sampled; reference noise "
          f"{100 * ref_rms:.2f} %; radiosity bake {meta['bake_s']:.1f} s on {meta['threads']} "
          f"threads (lightmap error {100 * lm_net:.2f} %, gather {100 * ga_net:.2f} %, net)\n")
    print("| Cycles samples | bake s | error | error net | texels Cycles left empty | on the "
          "texels it baked: Cycles / radiosity lightmap / gather (net) |")
    print("|---:|---:|---:|---:|---:|---|")
    for r in rows:
        c = r["covered"]
        on = (f"{100 * c['cycles']:.2f} / {100 * c['lightmap']:.2f} / {100 * c['gather']:.2f} % "
              f"({c['texels']} texels)" if c else "all")
        print(f"| {r['samples']} | {r['bake_s']:.1f} | {100 * r['error']:.2f} % | "
              f"{100 * r['error_net']:.2f} % | {r['empty']} of {len(xs)} | {on} |")
    out = {"stem": a.stem, "width": W, "height": H, "texels": meta["texels"],
           "reference_rms": ref_rms, "radiosity_bake_s": meta["bake_s"],
           "lightmap_error_net": lm_net, "gather_error_net": ga_net,
           "seconds_per_sample": b, "fixed_s": c0, "runs": rows}

    # Projections on the texels Cycles baked (all of them where it left none empty): the
    # samples for which its error there equals the radiosity bake's error there.
    c = last["covered"]
    cy_err = c["cycles"] if c else last["error_net"]
    targets = ((("lightmap", c["lightmap"]), ("gather", c["gather"])) if c
               else (("lightmap", lm_net), ("gather", ga_net)))
    where = f"on the {c['texels']} sampled texels Cycles baked" if c else "on every sampled texel"
    for what, e in targets:
        n = last["samples"] * (cy_err / e) ** 2
        secs = c0 + b * n
        out[f"cycles_samples_for_{what}"] = n
        out[f"cycles_s_for_{what}"] = secs
        print(f"\nCycles for the radiosity {what}'s error {where} ({100 * e:.2f} %): about "
              f"{n:.0f} samples, {secs:.1f} s = {secs / meta['bake_s']:.2f} x the radiosity bake")
    if a.json:
        with open(a.json, "w") as f:
            json.dump(out, f, indent=1)


main()
