#!/usr/bin/env python3
"""Writes the procedural scenes of the generalization suite (scripts/generalization.py) into
scenes/suite/: OBJ + MTL + camera JSON per scene, metres, y up. Seeded: the same files on every
run (the committed ones are its output).

    python3 scripts/gen_scenes.py [OUTDIR]        # default scenes/suite

Scenes (each a different kind of light transport):

- window-office: an office lit only through two windows in a thick wall by a bright sky panel
  outside (and the ground outside): daylight through an opening, the room lit mostly
  indirectly.
- furnished-room: a room with tables on 4 cm legs, chairs, boxes on the floor and shelves with
  books, lit by ceiling panels: thin features, contacts and contact shadows.
- city-block: buildings on a large ground plane under a sky panel with a sun-like emitter:
  an open scene, a quarter of the light escapes to the open; hard sun shadows.
- bright-cube: a room lit by one 8 cm emitting cube of high radiance above a table: a tiny,
  very bright emitter.

Conventions: every face is counter-clockwise seen from its front (rooms face inward, objects
outward); faces that would lie on another surface (the bottom of a box on the floor, the ends
of a shelf board between two side panels) are left out, so no two faces coincide. The script
checks each object: no degenerate or duplicate faces, every edge shared by two faces of the
object runs in opposite directions in them (consistent winding), and closed objects have the
sign of volume their role asks for.
"""
import json, math, pathlib, random, sys

EPS = 1e-9


def sub(a, b): return tuple(x - y for x, y in zip(a, b))
def add(a, b): return tuple(x + y for x, y in zip(a, b))
def cross(a, b): return (a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0])
def dot(a, b): return sum(x * y for x, y in zip(a, b))
def norm(a): return math.sqrt(dot(a, a))
def scale(a, s): return tuple(x * s for x in a)
def unit(a): return scale(a, 1 / norm(a))


class Mesh:
    def __init__(self):
        self.verts, self.vindex, self.objects, self.mtls = [], {}, [], {}

    def material(self, name, kd, ke=None):
        self.mtls[name] = (kd, ke)

    def obj(self, name, mtl, closed=None):
        """Starts an object; closed: None (open), 'out' (an object) or 'in' (a room)."""
        assert mtl in self.mtls, mtl
        assert all(o["name"] != name for o in self.objects), name
        self.objects.append({"name": name, "mtl": mtl, "faces": [], "closed": closed})

    def v(self, p):
        key = tuple(round(c, 6) + 0.0 for c in p)
        if key not in self.vindex:
            self.vindex[key] = len(self.verts)
            self.verts.append(key)
        return self.vindex[key]

    def face(self, pts):
        self.objects[-1]["faces"].append([self.v(p) for p in pts])

    def rect(self, axis, sign, c, a, b):
        """Axis-aligned rectangle at coordinate c on `axis`, spanning a = (a0, a1) on the next
        axis (cyclically) and b on the one after, facing sign (+1/-1) along axis."""
        j, k = (axis + 1) % 3, (axis + 2) % 3

        def p(u, w):
            q = [0.0, 0.0, 0.0]
            q[axis], q[j], q[k] = c, u, w
            return tuple(q)
        pts = [p(a[0], b[0]), p(a[1], b[0]), p(a[1], b[1]), p(a[0], b[1])]  # e_j x e_k = e_axis
        self.face(pts if sign > 0 else pts[::-1])

    def rect_holes(self, axis, sign, c, a, b, holes):
        """Rectangle with rectangular holes [(a0, a1, b0, b1)], as a grid of quads (no
        T-junctions inside the wall)."""
        us = sorted({a[0], a[1], *[h[0] for h in holes], *[h[1] for h in holes]})
        ws = sorted({b[0], b[1], *[h[2] for h in holes], *[h[3] for h in holes]})
        for u0, u1 in zip(us, us[1:]):
            for w0, w1 in zip(ws, ws[1:]):
                um, wm = (u0 + u1) / 2, (w0 + w1) / 2
                if any(h[0] < um < h[1] and h[2] < wm < h[3] for h in holes):
                    continue
                self.rect(axis, sign, c, (u0, u1), (w0, w1))

    def box(self, lo, hi, skip=(), inward=False):
        """Axis-aligned box, faces outward (inward for a room); skip: faces left out, named
        '-x', '+x', '-y', '+y', '-z', '+z'."""
        for axis, n in enumerate("xyz"):
            j, k = (axis + 1) % 3, (axis + 2) % 3
            for sign, c in ((-1, lo[axis]), (1, hi[axis])):
                if ("+" if sign > 0 else "-") + n in skip:
                    continue
                self.rect(axis, -sign if inward else sign, c, (lo[j], hi[j]), (lo[k], hi[k]))

    def quad(self, center, normal, size_u, size_v, up=(0, 1, 0)):
        """A free-standing square-ish quad facing `normal` (an emitter far away)."""
        n = unit(normal)
        u = unit(cross(up, n)) if norm(cross(up, n)) > 1e-6 else unit(cross((1, 0, 0), n))
        w = cross(n, u)
        hu, hw = scale(u, size_u / 2), scale(w, size_v / 2)
        self.face([sub(sub(center, hu), hw), sub(add(center, hu), hw),
                   add(add(center, hu), hw), add(sub(center, hu), hw)])

    # ---- checks ----
    def check(self):
        seen = set()
        tris = 0
        for o in self.objects:
            edges = {}
            vol = 0.0
            for f in o["faces"]:
                assert len(set(f)) == len(f), f"{o['name']}: repeated vertex"
                pts = [self.verts[i] for i in f]
                n = (0.0, 0.0, 0.0)
                for i in range(1, len(pts) - 1):
                    n = add(n, cross(sub(pts[i], pts[0]), sub(pts[i + 1], pts[0])))
                assert norm(n) > 1e-8, f"{o['name']}: degenerate face"
                key = frozenset(f)
                assert key not in seen, f"{o['name']}: duplicate face"
                seen.add(key)
                for i in range(len(f)):
                    e = (f[i], f[(i + 1) % len(f)])
                    assert e not in edges, f"{o['name']}: edge {e} twice in one direction (winding)"
                    edges[e] = True
                for i in range(1, len(pts) - 1):
                    vol += dot(pts[0], cross(pts[i], pts[i + 1])) / 6
                tris += len(f) - 2
            if o["closed"]:
                assert all((b, a) in edges for a, b in edges), f"{o['name']}: not closed"
                want = 1 if o["closed"] == "out" else -1
                assert vol * want > 0, f"{o['name']}: wound the wrong way (volume {vol})"
        return tris

    def write(self, outdir, name, camera):
        tris = self.check()
        outdir.mkdir(parents=True, exist_ok=True)
        with open(outdir / f"{name}.mtl", "w") as f:
            f.write(f"# {name}: written by scripts/gen_scenes.py. Kd: diffuse reflectance, Ke: emitted radiance W/(sr m^2)\n")
            for m, (kd, ke) in self.mtls.items():
                f.write(f"newmtl {m}\nKd {kd[0]:g} {kd[1]:g} {kd[2]:g}\n")
                if ke:
                    f.write(f"Ke {ke[0]:g} {ke[1]:g} {ke[2]:g}\n")
        with open(outdir / f"{name}.obj", "w") as f:
            f.write(f"# {name}: written by scripts/gen_scenes.py (seeded); metres, y up, faces CCW from the front\n")
            f.write(f"mtllib {name}.mtl\n")
            for p in self.verts:
                f.write("v %s %s %s\n" % tuple(f"{c:.6g}" for c in p))
            for o in self.objects:
                f.write(f"o {o['name']}\nusemtl {o['mtl']}\n")
                for fc in o["faces"]:
                    f.write("f " + " ".join(str(i + 1) for i in fc) + "\n")
        json.dump(camera, open(outdir / f"{name}.camera.json", "w"))
        print(f"{name}: {len(self.verts)} vertices, {sum(len(o['faces']) for o in self.objects)} faces, "
              f"{tris} triangles, {len(self.objects)} objects")


def room_shell(m, W, H, D, far_wall, far_mtl):
    """A closed W x H x D room, faces inward: floor, ceiling, three walls of material "wall"
    and the x = W wall as its own object `far_wall` of material `far_mtl`."""
    m.obj("floor", "floor"); m.rect(1, 1, 0, (0, D), (0, W))
    m.obj("ceiling", "ceiling"); m.rect(1, -1, H, (0, D), (0, W))
    m.obj("walls", "wall")
    m.rect(0, 1, 0, (0, H), (0, D))
    m.rect(2, 1, 0, (0, W), (0, H))
    m.rect(2, -1, D, (0, W), (0, H))
    m.obj(far_wall, far_mtl)
    m.rect(0, -1, W, (0, H), (0, D))


def table(m, name, x, z, w, d, h=0.76, top=0.04, leg=0.04, mtl="wood"):
    """A table at (x, z) (corner), w along x, d along z: a top and four thin legs."""
    m.obj(f"{name}_top", mtl, closed="out")
    m.box((x, h - top, z), (x + w, h, z + d))
    for i, (lx, lz) in enumerate([(x + 0.03, z + 0.03), (x + w - 0.03 - leg, z + 0.03),
                                  (x + 0.03, z + d - 0.03 - leg), (x + w - 0.03 - leg, z + d - 0.03 - leg)]):
        m.obj(f"{name}_leg{i}", mtl)
        m.box((lx, 0, lz), (lx + leg, h - top, lz + leg), skip=("-y", "+y"))


def chair(m, name, x, z, facing, mtl="chair"):
    """A chair with its seat centred at (x, z), its back on the side away from `facing`
    ('+z', '-z', '+x', '-x': the way a sitter looks)."""
    s, sh, st, leg = 0.44, 0.45, 0.04, 0.03
    x0, z0 = x - s / 2, z - s / 2
    m.obj(f"{name}_seat", mtl, closed="out")
    m.box((x0, sh - st, z0), (x0 + s, sh, z0 + s))
    for i, (lx, lz) in enumerate([(x0 + 0.02, z0 + 0.02), (x0 + s - 0.02 - leg, z0 + 0.02),
                                  (x0 + 0.02, z0 + s - 0.02 - leg), (x0 + s - 0.02 - leg, z0 + s - 0.02 - leg)]):
        m.obj(f"{name}_leg{i}", mtl)
        m.box((lx, 0, lz), (lx + leg, sh - st, lz + leg), skip=("-y", "+y"))
    bt = 0.03
    if facing == "+z": lo, hi = (x0, sh, z0), (x0 + s, sh + 0.42, z0 + bt)
    elif facing == "-z": lo, hi = (x0, sh, z0 + s - bt), (x0 + s, sh + 0.42, z0 + s)
    elif facing == "+x": lo, hi = (x0, sh, z0), (x0 + bt, sh + 0.42, z0 + s)
    else: lo, hi = (x0 + s - bt, sh, z0), (x0 + s, sh + 0.42, z0 + s)
    m.obj(f"{name}_back", mtl)
    m.box(lo, hi, skip=("-y",))


def shelf(m, rng, name, x, z, w=1.0, d=0.32, h=1.9, boards=5, against="-z", mtl="shelf"):
    """A shelf unit standing on the floor, its back 1 cm from a wall at z (against '-z': the
    wall is at smaller z, the unit extends to +z), with books on its boards."""
    t = 0.02
    if against == "-z": z0 = z + 0.01
    else: z0 = z - 0.01 - d
    m.obj(f"{name}_sides", mtl)
    m.box((x, 0, z0), (x + t, h, z0 + d), skip=("-y",))
    m.box((x + w - t, 0, z0), (x + w, h, z0 + d), skip=("-y",))
    m.obj(f"{name}_boards", mtl)
    ys = [0.08 + i * (h - 0.12) / (boards - 1) for i in range(boards)]
    for y in ys:
        m.box((x + t, y - t, z0), (x + w - t, y, z0 + d), skip=("-x", "+x"))
    m.obj(f"{name}_books", "books")
    for y in ys[:-1]:
        bx = x + t + 0.02
        while True:
            bw = rng.uniform(0.02, 0.06)
            if bx + bw > x + w - t - 0.02:
                break
            if rng.random() < 0.8:
                bh = rng.uniform(0.18, 0.30)
                bd = rng.uniform(0.16, 0.24)
                front = z0 + d - 0.02 if against == "-z" else z0 + 0.02
                zz = (front - bd, front) if against == "-z" else (front, front + bd)
                m.box((bx, y, zz[0]), (bx + bw, y + bh, zz[1]), skip=("-y",))
            bx += bw + 0.003


def window_office(out):
    m = Mesh()
    m.material("wall", (0.7, 0.68, 0.63))
    m.material("ceiling", (0.8, 0.8, 0.8))
    m.material("floor", (0.35, 0.27, 0.2))
    m.material("reveal", (0.75, 0.75, 0.72))
    m.material("facade", (0.5, 0.45, 0.4))
    m.material("ground", (0.25, 0.3, 0.2))
    m.material("desk", (0.6, 0.55, 0.45))
    m.material("cabinet", (0.3, 0.35, 0.5))
    m.material("sky", (0, 0, 0), (6.0, 7.0, 9.0))
    W, H, D, T = 6.0, 3.0, 5.0, 0.25       # room x, y, z; wall thickness; window wall at z = 0
    windows = [(0.8, 2.4, 0.9, 2.3), (3.6, 5.2, 0.9, 2.3)]  # x0, x1, y0, y1
    m.obj("floor", "floor"); m.rect(1, 1, 0, (0, D), (0, W))
    m.obj("ceiling", "ceiling"); m.rect(1, -1, H, (0, D), (0, W))
    m.obj("walls", "wall")
    m.rect(0, 1, 0, (0, H), (0, D))       # x = 0 facing +x
    m.rect(0, -1, W, (0, H), (0, D))      # x = W facing -x
    m.rect(2, -1, D, (0, W), (0, H))      # back wall z = D facing -z
    # Window wall z = 0 facing +z, with holes: rect axis z spans (x, y).
    m.rect_holes(2, 1, 0, (0, W), (0, H), windows)
    m.obj("reveals", "reveal")
    for x0, x1, y0, y1 in windows:
        m.rect(1, 1, y0, (-T, 0), (x0, x1))   # sill, facing up (axis y spans z, x)
        m.rect(1, -1, y1, (-T, 0), (x0, x1))  # head, facing down
        m.rect(0, 1, x0, (y0, y1), (-T, 0))   # left jamb facing +x (axis x spans y, z)
        m.rect(0, -1, x1, (y0, y1), (-T, 0))  # right jamb facing -x
    m.obj("facade", "facade")
    m.rect_holes(2, -1, -T, (-0.5, W + 0.5), (0, H + 0.5), windows)
    m.obj("ground", "ground")
    m.rect(1, 1, 0, (-14.0, -T), (-8.0, W + 8.0))
    m.obj("sky", "sky")
    m.rect(2, 1, -14.0, (-8.0, W + 8.0), (0, 12.0))   # a vertical sky panel facing the window
    table(m, "desk1", 1.0, 1.2, 1.6, 0.8, mtl="desk")
    table(m, "desk2", 3.5, 2.6, 1.6, 0.8, mtl="desk")
    m.obj("cabinet", "cabinet", closed=None)
    m.box((4.9, 0, 4.45), (5.9, 1.2, 4.99), skip=("-y",))
    chair(m, "chair1", 1.8, 2.35, "-z", mtl="cabinet")
    chair(m, "chair2", 4.3, 2.1, "+z", mtl="cabinet")
    # From beside the window wall into the room: the windows and the sky are behind the camera.
    cam = {"eye": [5.5, 1.7, 0.5], "look_at": [2.0, 0.8, 4.0], "up": [0, 1, 0],
           "fov_y_deg": 60, "width": 160, "height": 120}
    m.write(out, "window-office", cam)


def furnished_room(out):
    rng = random.Random(11)
    m = Mesh()
    m.material("floor", (0.45, 0.4, 0.35))
    m.material("wall", (0.72, 0.7, 0.65))
    m.material("accent", (0.6, 0.25, 0.15))
    m.material("ceiling", (0.8, 0.8, 0.8))
    m.material("wood", (0.5, 0.33, 0.18))
    m.material("chair", (0.2, 0.3, 0.55))
    m.material("shelf", (0.65, 0.6, 0.5))
    m.material("books", (0.55, 0.2, 0.2))
    m.material("box", (0.6, 0.5, 0.3))
    m.material("panel", (0, 0, 0), (30.0, 29.0, 26.0))
    W, H, D = 8.0, 3.0, 6.0
    room_shell(m, W, H, D, "accent_wall", "accent")
    m.obj("panels", "panel")
    for px in (1.5, 3.7, 5.9):
        for pz in (1.6, 4.0):
            m.rect(1, -1, H - 0.01, (pz, pz + 0.6), (px, px + 1.2))
    # Two tables with chairs, a long table.
    table(m, "table1", 1.2, 1.5, 1.6, 0.8)
    table(m, "table2", 4.6, 3.6, 1.6, 0.8)
    table(m, "table3", 1.2, 3.9, 2.4, 0.9)
    k = 0
    for (tx, tz, tw, td) in [(1.2, 1.5, 1.6, 0.8), (4.6, 3.6, 1.6, 0.8), (1.2, 3.9, 2.4, 0.9)]:
        for cx in (tx + tw * 0.3, tx + tw * 0.7):
            chair(m, f"chair{k}", cx, tz - 0.15, "+z"); k += 1
            chair(m, f"chair{k}", cx + 0.05, tz + td + 0.15, "-z"); k += 1
    # Shelves along the z = 0 wall and the z = D wall.
    shelf(m, rng, "shelf1", 4.4, 0.0, against="-z")
    shelf(m, rng, "shelf2", 5.5, 0.0, against="-z")
    shelf(m, rng, "shelf3", 6.6, 0.0, w=0.8, boards=4, against="-z")
    shelf(m, rng, "shelf4", 0.4, D, w=0.7, against="+z")
    # Boxes on the floor, placed without overlap outside the furniture.
    busy = [(1.0, 3.0, 1.0, 2.8), (4.4, 6.4, 3.1, 4.9), (1.0, 3.8, 3.4, 5.3), (4.3, 7.5, 0, 0.45), (0.3, 1.2, 5.5, 6.0)]
    boxes = 0
    while boxes < 12:
        w, d, h = rng.uniform(0.2, 0.7), rng.uniform(0.2, 0.7), rng.uniform(0.15, 0.8)
        x, z = rng.uniform(0.1, W - 0.1 - w), rng.uniform(0.1, D - 0.1 - d)
        r = (x - 0.05, x + w + 0.05, z - 0.05, z + d + 0.05)
        if any(r[0] < b[1] and b[0] < r[1] and r[2] < b[3] and b[2] < r[3] for b in busy):
            continue
        busy.append(r)
        m.obj(f"box{boxes}", "box")
        m.box((x, 0, z), (x + w, h, z + d), skip=("-y",))
        boxes += 1
    # A high corner view, tilted so that the ceiling panels stay out of the picture.
    cam = {"eye": [7.5, 2.6, 5.7], "look_at": [3.5, 0.0, 2.5], "up": [0, 1, 0],
           "fov_y_deg": 50, "width": 160, "height": 120}
    m.write(out, "furnished-room", cam)


def city_block(out):
    rng = random.Random(7)
    m = Mesh()
    m.material("ground", (0.3, 0.3, 0.28))
    m.material("plaza", (0.55, 0.5, 0.45))
    for i, c in enumerate([(0.6, 0.55, 0.5), (0.45, 0.45, 0.5), (0.7, 0.65, 0.55), (0.5, 0.35, 0.3)]):
        m.material(f"facade{i}", c)
    m.material("kiosk", (0.3, 0.45, 0.3))
    m.material("sky", (0, 0, 0), (0.8, 0.9, 1.1))
    m.material("sun", (0, 0, 0), (14000.0, 13000.0, 11500.0))
    G = 400.0
    m.obj("ground", "ground")
    # The ground with the plaza (40 x 40 m at the centre) cut out as its own object.
    m.rect_holes(1, 1, 0, (-G, G), (-G, G), [(-20, 20, -20, 20)])
    m.obj("plaza", "plaza"); m.rect(1, 1, 0, (-20, 20), (-20, 20))
    lot, street = 30.0, 10.0
    n = 0
    for i in range(-3, 3):
        for j in range(-3, 3):
            x0, z0 = i * (lot + street) + street / 2, j * (lot + street) + street / 2
            if -1 <= i <= 0 and -1 <= j <= 0:
                continue                      # the plaza's four lots
            # Split the lot into 1-3 buildings along x.
            parts = rng.choice([1, 2, 2, 3])
            cuts = sorted(rng.uniform(0.25, 0.75) * lot for _ in range(parts - 1))
            xs = [0.0, *cuts, lot]
            for a, b in zip(xs, xs[1:]):
                if b - a < 6:
                    continue
                h = rng.choice([8, 12, 15, 20, 25, 35, 50]) * rng.uniform(0.8, 1.2)
                d = rng.uniform(0.6, 1.0) * lot
                m.obj(f"building{n}", f"facade{rng.randrange(4)}")
                m.box((x0 + a + 0.5, 0, z0), (x0 + b - 0.5, h, z0 + d), skip=("-y",))
                n += 1
    for k, (x, z) in enumerate([(-8, -6), (6, 9), (10, -10)]):
        m.obj(f"kiosk{k}", "kiosk")
        m.box((x, 0, z), (x + 3, 2.8, z + 2), skip=("-y",))
    m.obj("sky", "sky"); m.rect(1, -1, 150.0, (-G, G), (-G, G))
    el, az = math.radians(40), math.radians(-60)
    sdir = (math.cos(el) * math.sin(az), math.sin(el), -math.cos(el) * math.cos(az))
    m.obj("sun", "sun"); m.quad(scale(sdir, 140.0 / math.sin(el)), scale(sdir, -1), 8.0, 8.0)
    # Looking down enough that neither the sky panel nor the ground's edge is in the picture.
    cam = {"eye": [-80, 90, 95], "look_at": [5, 0, -5], "up": [0, 1, 0],
           "fov_y_deg": 45, "width": 160, "height": 120}
    m.write(out, "city-block", cam)


def bright_cube(out):
    m = Mesh()
    m.material("floor", (0.5, 0.45, 0.4))
    m.material("wall", (0.7, 0.7, 0.7))
    m.material("blue", (0.2, 0.3, 0.6))
    m.material("ceiling", (0.8, 0.8, 0.8))
    m.material("wood", (0.5, 0.33, 0.18))
    m.material("sofa", (0.55, 0.2, 0.15))
    m.material("lamp", (0, 0, 0), (16000.0, 14000.0, 10000.0))
    W, H, D = 5.0, 2.7, 4.0
    room_shell(m, W, H, D, "blue_wall", "blue")
    table(m, "table", 1.8, 1.5, 1.4, 0.9)
    m.obj("sofa_base", "sofa", closed=None)
    m.box((0.3, 0, 0.4), (2.3, 0.42, 1.2), skip=("-y",))
    m.obj("sofa_back", "sofa", closed=None)
    m.box((0.3, 0.42, 0.4), (2.3, 0.85, 0.6), skip=("-y",))
    m.obj("cabinet", "wood", closed=None)
    m.box((4.2, 0, 2.6), (4.95, 1.0, 3.9), skip=("-y",))
    s = 0.08
    c = (2.5, 1.9, 1.95)
    m.obj("lamp", "lamp", closed="out")
    m.box(sub(c, (s / 2,) * 3), add(c, (s / 2,) * 3))
    # The lamp is above the top of the picture (its few pixels would outweigh the rest).
    cam = {"eye": [4.7, 1.6, 3.8], "look_at": [2.3, 0.0, 1.5], "up": [0, 1, 0],
           "fov_y_deg": 55, "width": 160, "height": 120}
    m.write(out, "bright-cube", cam)


def main():
    out = pathlib.Path(sys.argv[1] if len(sys.argv) > 1 else pathlib.Path(__file__).parent.parent / "scenes" / "suite")
    for f in (window_office, furnished_room, city_block, bright_cube):
        f(out)


if __name__ == "__main__":
    main()
