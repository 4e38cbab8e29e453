"""Tests of the radiosity Python package: loading, solving, rendering to NumPy, probes
against a closed form, per-vertex irradiance, errors with the library's messages, keyword
validation, progress callbacks, the GIL released, and save/load rendering bit-identically."""

import math
import threading
import time
import warnings

import numpy as np
import pytest

import radiosity

# A fast Cornell box: hierarchical at a coarse tolerance, small images.
FAST = dict(tolerance=1e-3, width=32, height=24, spp=1)


@pytest.fixture(scope="module")
def cornell():
    return radiosity.solve(radiosity.load("cornell-box"), **FAST)


def floor_under_emitter(s=0.3, h=0.5, ke=1.0):
    """A black 2 x 2 floor of 8 triangles (9 shared vertices, the middle one at the origin)
    under an s x s emitter at height h facing down, Ke = ke: nothing reflects, so the floor's
    irradiance is pi Ke F with the point-to-rectangle form factor F."""
    vertices = [[i - 1.0, j - 1.0, 0.0] for j in range(3) for i in range(3)]
    triangles = []
    for j in range(2):
        for i in range(2):
            v = 3 * j + i
            triangles += [[v, v + 1, v + 4], [v, v + 4, v + 3]]
    e = len(vertices)
    vertices += [[-s, -s, h], [-s, s, h], [s, s, h], [s, -s, h]]
    triangles += [[e, e + 1, e + 2], [e, e + 2, e + 3]]
    return radiosity.Scene.from_arrays(
        np.array(vertices),
        np.array(triangles),
        reflectance=np.zeros((2, 3)),
        material_ids=np.array([0] * 8 + [1, 1]),
        emission=np.array([[0.0] * 3, [ke] * 3]),
        name="floor",
    )


def element_to_rectangle(a, b, c):
    """Howell B-3: a differential element below the corner of a parallel a x b rectangle
    at height c."""
    x, y = a / c, b / c
    sx, sy = math.sqrt(1 + x * x), math.sqrt(1 + y * y)
    return (x / sx * math.atan(y / sx) + y / sy * math.atan(x / sy)) / (2 * math.pi)


def test_load_builtin_and_files(tmp_path):
    scene = radiosity.load("cornell-box")
    assert scene.name == "cornell-box"
    assert scene.polygon_count > 10
    assert "cornell-box" in radiosity.BUILTIN_SCENES
    (tmp_path / "quad.mtl").write_text("newmtl grey\nKd 0.5 0.5 0.5\n")
    (tmp_path / "quad.obj").write_text(
        "mtllib quad.mtl\nusemtl grey\nv 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nf 1 2 3 4\n"
    )
    quad = radiosity.load(str(tmp_path / "quad.obj"))
    assert quad.name == "quad" and quad.polygon_count == 1
    merged = radiosity.load(tmp_path / "quad.obj", "cornell-box")
    assert merged.polygon_count == scene.polygon_count + 1
    with pytest.raises(radiosity.RadiosityError, match="missing.obj: No such file"):
        radiosity.load(tmp_path / "missing.obj")
    with pytest.raises(radiosity.RadiosityError, match="no such file, and not a built-in scene"):
        radiosity.load("cornel-box")


def test_solve_and_render_to_numpy(cornell):
    img = cornell.render()
    assert img.shape == (24, 32, 3) and img.dtype == np.float32
    assert np.isfinite(img).all() and (img >= 0).all()
    # Radiance of the lit box, W/(sr m^2): walls around 0.1, the light itself about 16.
    assert 0.05 < img.mean() < 2.0, img.mean()
    # Deterministic, and independent of the thread count.
    assert np.array_equal(img, cornell.render(threads=1))
    big = cornell.render(width=40, height=30, spp=4, display="smooth")
    assert big.shape == (30, 40, 3)
    report = cornell.report
    assert report["scene"] == "cornell-box"
    assert report["patches"] == cornell.patch_count
    assert report["settings"]["solver"]["method"] == "hierarchical"
    assert report["solver"]["residual"] < 1e-3


def test_probe_against_the_closed_form_and_vertex_irradiance():
    s, h, ke = 0.3, 0.5, 1.0
    solved = radiosity.solve(floor_under_emitter(s, h, ke), solver="gauss-seidel", patch_size=0.1)
    exact = math.pi * ke * 4 * element_to_rectangle(s, s, h)
    e = solved.probe([[0.0, 0.0, 0.0]], [[0.0, 0.0, 1.0]])
    assert e.shape == (1, 3)
    # The patch mean of a peak: 0.9 % below the point value (see the Rust test).
    assert abs(e[0, 0] / exact - 1) < 0.015, (e, exact)
    # Grids: any leading shape, one normal for all points; NaN off the surfaces.
    grid = np.stack(np.meshgrid(np.linspace(-0.9, 0.9, 5), np.linspace(-0.9, 0.9, 4)), -1)
    points = np.concatenate([grid, np.zeros(grid.shape[:2] + (1,))], -1)
    values = solved.probe(points, [0, 0, 1])
    assert values.shape == (4, 5, 3) and np.isfinite(values).all()
    assert np.isnan(solved.probe([[0, 0, 0.25]], [[0, 0, 1]])).all()
    b = solved.probe([[0, 0, 0.0]], [[0, 0, 1]], quantity="radiosity")
    assert b[0, 0] == 0.0, "a black floor reflects nothing"
    # Per input vertex: 13 vertices. The middle one is the node value there; the probe reads
    # the smooth display's field (its patch's interpolant shifted to keep the patch's mean),
    # which is closer to the point value (measured 0.9754 against the node's 0.9694 and the
    # point's 0.9779).
    v = solved.vertex_irradiance()
    assert v.shape == (13, 3)
    assert abs(v[4, 0] / exact - 1) < 0.015, (v[4], exact)
    assert abs(e[0, 0] / exact - 1) <= abs(v[4, 0] / exact - 1) + 1e-9, (e, v[4], exact)
    assert (v[9:] == 0).all(), "the emitter receives nothing"
    assert solved.corner_irradiance().shape == (30, 3)


def test_measure_by_final_gather_at_the_point_and_in_the_air():
    s, h, ke = 0.3, 0.5, 1.0
    solved = radiosity.solve(floor_under_emitter(s, h, ke), probe_accuracy=0.005)
    exact = math.pi * ke * 4 * element_to_rectangle(s, s, h)
    e, err = solved.measure([[0.0, 0.0, 0.0]], [0.0, 0.0, 1.0])
    assert e.shape == (1, 3) and err.shape == (1, 3)
    # The point value itself (the direct light in closed form), not a patch mean.
    assert abs(e[0, 0] / exact - 1) < 0.002, (e, exact)
    # Free-standing: halfway up, under the emitter's centre (a square at distance h / 2).
    e2, _ = solved.measure([[0.0, 0.0, h / 2]], [0.0, 0.0, 1.0])
    exact2 = math.pi * ke * 4 * element_to_rectangle(s, s, h / 2)
    assert abs(e2[0, 0] / exact2 - 1) < 0.002, (e2, exact2)


def test_vertex_irradiance_of_a_loaded_scene_is_per_polygon_corner(cornell):
    v = cornell.vertex_irradiance()
    assert v.shape == cornell.corner_irradiance().shape
    assert v.shape[1] == 3 and np.isfinite(v).all() and (v >= 0).all()


def test_errors_carry_the_library_messages():
    with pytest.raises(radiosity.RadiosityError, match="reflects less than it receives"):
        radiosity.Scene.from_arrays([[0, 0, 0], [1, 0, 0], [0, 1, 0]], [[0, 1, 2]], [[1.2, 0.5, 0.5]])
    with pytest.raises(radiosity.RadiosityError, match="triangle 0: vertex index 7 is out of range"):
        radiosity.Scene.from_arrays([[0, 0, 0], [1, 0, 0], [0, 1, 0]], [[0, 1, 7]], [[0.5, 0.5, 0.5]])
    with pytest.raises(radiosity.RadiosityError, match=r"vertices must be an \(N, 3\) array"):
        radiosity.Scene.from_arrays([0, 0, 0], [[0, 1, 2]], [[0.5] * 3])
    assert issubclass(radiosity.RadiosityError, ValueError)
    with pytest.warns(radiosity.RadiosityWarning, match="no emitter"):
        dark = radiosity.Scene.from_arrays(
            [[0, 0, 0], [1, 0, 0], [0, 1, 0]], [[0, 1, 2]], [{"name": "grey", "reflectance": [0.5] * 3}]
        )
    assert dark.materials == ["grey"]


def test_keywords_are_validated(cornell):
    scene = radiosity.load("cornell-box")
    with pytest.raises(TypeError, match="unexpected keyword argument 'tolerence'"):
        radiosity.solve(scene, tolerence=1e-3)
    with pytest.raises(TypeError, match="'spp' must be a non-negative integer, not float"):
        radiosity.solve(scene, spp=2.5)
    # The library names settings fields; the messages here name the keywords instead.
    with pytest.raises(radiosity.RadiosityError, match="`spp` must be between 1 and 65536"):
        radiosity.solve(scene, spp=0)
    # Two-sided is solved hierarchically too, and auto picks that.
    assert radiosity.solve(scene, two_sided=True, solver="auto", tolerance=1e-2).settings["solver"]["method"] == "hierarchical"
    with pytest.raises(radiosity.RadiosityError, match="solver 'magic' is not one of"):
        radiosity.solve(scene, solver="magic")
    with pytest.raises(TypeError, match="solve setting 'tolerance'"):
        cornell.render(tolerance=1e-5)
    with pytest.raises(radiosity.RadiosityError, match="fov_y_deg is 200"):
        cornell.render(camera={"eye": [0, 0, 1], "look_at": [0, 0, 0], "up": [0, 1, 0], "fov_y_deg": 200})
    cam = cornell.camera(width=10, height=8)
    assert (cam["width"], cam["height"]) == (10, 8)
    assert cornell.render(camera=cam).shape == (8, 10, 3)


def test_progress_callbacks_and_their_exceptions():
    calls = []
    solved = radiosity.solve(radiosity.load("cornell-box"), progress=lambda *a: calls.append(a), **FAST)
    stages = [c[0] for c in calls]
    assert "sweeps" in stages
    assert all(isinstance(s, str) and isinstance(d, int) and isinstance(t, int) for s, d, t in calls)
    rows = [c for c in calls if c[0] == "render"]
    assert not rows, "solve() renders nothing"
    calls.clear()
    solved.render(progress=lambda *a: calls.append(a))
    assert calls[0] == ("render", 0, 24) and calls[-1] == ("render", 24, 24)

    def stop(*_):
        raise KeyboardInterrupt("stop")

    with pytest.raises(KeyboardInterrupt, match="stop"):
        solved.render(progress=stop)


def test_the_gil_is_released_while_solving():
    scene = radiosity.load("cornell-box")
    done = threading.Event()
    result = {}

    def work():
        result["solved"] = radiosity.solve(scene, tolerance=1e-4, threads=1)
        done.set()

    t = threading.Thread(target=work)
    t.start()
    ticks = 0
    start = time.perf_counter()
    while not done.is_set():
        ticks += 1
        time.sleep(0.001)
    elapsed = time.perf_counter() - start
    t.join()
    assert result["solved"].patch_count > 1000
    # With the GIL held this loop would stall for the whole solve.
    assert ticks > 0.2 * elapsed / 0.001 and ticks > 20, (ticks, elapsed)


def test_saved_and_reloaded_renders_bit_identically(cornell, tmp_path):
    path = tmp_path / "cornell.solved"
    cornell.save(path)
    back = radiosity.Solved.load(str(path))
    a = cornell.render(spp=4)
    b = back.render(spp=4)
    assert np.array_equal(a.view(np.uint32), b.view(np.uint32))
    assert back.settings == cornell.settings
    assert back.report == cornell.report
    path.write_bytes(path.read_bytes()[:1000])
    with pytest.raises(radiosity.RadiosityError, match="truncated solved-scene file") as e:
        radiosity.Solved.load(path)
    assert str(path) in str(e.value)


def test_write_outputs(cornell, tmp_path):
    files = cornell.write(tmp_path / "out")
    assert [f.rsplit(".", 1)[1] for f in files] == ["exr", "png", "glb", "json"]
    for f in files:
        with open(f, "rb") as fh:
            assert len(fh.read()) > 0
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        import json

        with open(files[3]) as fh:
            report = json.load(fh)
        assert report["camera"]["width"] == 32


def test_a_luminaire_file_lights_a_loaded_scene(tmp_path):
    # A grey floor facing up and an isotropic 1000 cd bulb 2 m above it, given as a
    # luminaire file among the scene files: the meter reads 1000 / 4 lux under it.
    (tmp_path / "floor.mtl").write_text("newmtl grey\nKd 0.5 0.5 0.5\n")
    (tmp_path / "floor.obj").write_text(
        "mtllib floor.mtl\nusemtl grey\nv -5 0 -5\nv -5 0 5\nv 5 0 5\nv 5 0 -5\nf 1 2 3 4\n"
    )
    (tmp_path / "lights.json").write_text(
        '[{"name": "bulb", "position": [0, 2, 0], "intensity": 1000}]'
    )
    scene = radiosity.load(tmp_path / "floor.obj", tmp_path / "lights.json")
    solved = radiosity.solve(scene, photometric=True)
    assert abs(solved.report["energy"]["emitted_w"][1] - 4000 * math.pi) < 1e-6
    e, err = solved.measure([[0, 0, 0]], [0, 1, 0])
    assert abs(e[0][1] - 250.0) < 1e-6
    with pytest.raises(radiosity.RadiosityError, match="lights.json: luminaire 'bulb'"):
        (tmp_path / "lights.json").write_text('[{"name": "bulb", "position": [0, 2, 0]}]')
        radiosity.load(tmp_path / "floor.obj", tmp_path / "lights.json")
