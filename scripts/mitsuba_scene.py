"""Builds a Mitsuba 3 scene dict from the OBJ + MTL that `radiosity scene` writes (shared by
mitsuba_reference.py and equal_error.py). One-sided diffuse BSDFs and area emitters, as in
radiosity: a face reflects and emits on its counter-clockwise front only."""
import os, tempfile
import mitsuba as mi
from mitsuba import ScalarTransform4f as T


def load(stem, camera, spp, max_depth=-1, sampler="independent"):
    mats, cur = {}, None
    for line in open(str(stem) + ".mtl"):
        w = line.split()
        if not w: continue
        if w[0] == "newmtl": cur = w[1]; mats[cur] = {"Kd": [0.5] * 3, "Ke": [0.0] * 3, "map": None}
        elif w[0] in ("Kd", "Ke"): mats[cur][w[0]] = [float(x) for x in w[1:4]]
        elif w[0] == "map_Kd": mats[cur]["map"] = line.split(None, 1)[1].strip()
    verts, uvs, faces, cur = [], [], {}, None
    for line in open(str(stem) + ".obj"):
        w = line.split()
        if not w: continue
        if w[0] == "v": verts.append([float(x) for x in w[1:4]])
        elif w[0] == "vt": uvs.append([float(x) for x in w[1:3]])
        elif w[0] == "usemtl": cur = w[1]
        elif w[0] == "f":
            idx = [int(x.split("/")[0]) - 1 for x in w[1:]]
            for k in range(1, len(idx) - 1):  # fan: the exported polygons are convex
                faces.setdefault(cur, []).append((idx[0], idx[k], idx[k + 1]))
    tmp = tempfile.mkdtemp()
    scene = {"type": "scene",
             "integrator": {"type": "path", "max_depth": max_depth, "rr_depth": 8, "hide_emitters": False}}
    for name, tris in faces.items():
        path = os.path.join(tmp, f"{name}.obj")
        m = mats[name]
        textured = m["map"] is not None and len(uvs) == len(verts)
        with open(path, "w") as f:
            for t in tris:
                for i in t: f.write("v %r %r %r\n" % tuple(verts[i]))
            if textured:
                for t in tris:
                    for i in t: f.write("vt %r %r\n" % tuple(uvs[i]))
            for k in range(len(tris)):
                a, b, c = 3 * k + 1, 3 * k + 2, 3 * k + 3
                f.write(f"f {a}/{a} {b}/{b} {c}/{c}\n" if textured else f"f {a} {b} {c}\n")
        # A texture replaces Kd (radiosity multiplies it by Kd, which is 0.999 for such files).
        refl = ({"type": "bitmap", "filename": m["map"]} if textured
                else {"type": "rgb", "value": m["Kd"]})
        shape = {"type": "obj", "filename": path, "face_normals": True,
                 "bsdf": {"type": "diffuse", "reflectance": refl}}
        if max(m["Ke"]) > 0:
            shape["emitter"] = {"type": "area", "radiance": {"type": "rgb", "value": m["Ke"]}}
        scene[name] = shape
    if camera is not None:
        scene["camera"] = {
            "type": "perspective", "fov": camera["fov_y_deg"], "fov_axis": "y",
            "to_world": T().look_at(origin=camera["eye"], target=camera["look_at"], up=camera["up"]),
            "film": {"type": "hdrfilm", "width": camera["width"], "height": camera["height"],
                     "rfilter": {"type": "box"}, "pixel_format": "rgb"},
            "sampler": {"type": sampler, "sample_count": spp}}
    return scene
