//! The Mitsuba scene reader: shapes with transforms, BSDFs and emitters by reference, the
//! camera, and refusals that name the line.

use radiosity::scene::mitsuba::load_mitsuba;
use std::path::Path;

fn write(dir: &Path, name: &str, text: &str) -> std::path::PathBuf {
    let p = dir.join(name);
    std::fs::write(&p, text).unwrap();
    p
}

const QUAD: &str = "v 0 0 0\nv 1 0 0\nv 1 0 1\nv 0 0 1\nf 1 4 3 2\n";

#[test]
fn reads_shapes_materials_emitters_and_the_camera() {
    let t = tempfile::tempdir().unwrap();
    write(t.path(), "quad.obj", QUAD);
    let xml = write(
        t.path(),
        "scene.xml",
        r#"<?xml version="1.0"?>
<scene version="2.2.1">
  <sensor type="perspective">
    <float name="fov" value="90"/>
    <transform name="to_world">
      <matrix value="1 0 0 0  0 1 0 2  0 0 1 -3  0 0 0 1"/>
    </transform>
    <film type="hdrfilm"><integer name="width" value="200"/><integer name="height" value="100"/></film>
  </sensor>
  <bsdf type="twosided" id="Red"><bsdf type="diffuse"><rgb name="reflectance" value="0.6, 0.1, 0.1"/></bsdf></bsdf>
  <bsdf type="dielectric" id="Glass"/>
  <emitter type="area" id="Lamp"><rgb name="radiance" value="5, 4, 3"/></emitter>
  <shape type="obj">
    <string name="filename" value="quad.obj"/>
    <transform name="to_world"><scale value="2"/><translate x="1" y="0" z="0"/></transform>
    <ref id="Red"/>
  </shape>
  <shape type="obj">
    <string name="filename" value="quad.obj"/>
    <transform name="to_world"><rotate x="1" angle="180"/><translate y="3"/></transform>
    <ref id="Lamp"/>
  </shape>
  <shape type="obj"><string name="filename" value="quad.obj"/><ref id="Glass"/></shape>
  <shape type="obj"><string name="filename" value="missing.obj"/></shape>
  <shape type="sphere"/>
</scene>"#,
    );
    let (scene, warnings) = load_mitsuba(&xml).unwrap();
    let w: Vec<&str> = warnings.iter().map(|w| w.0.as_str()).collect();
    eprintln!("{w:#?}");
    assert_eq!(
        scene.polygons.len(),
        2,
        "glass and missing shapes are left out"
    );
    // Scale 2 then translate x 1: the quad spans x 1..3.
    let xs: Vec<f64> = scene.polygons[0].vertices.iter().map(|v| v.x).collect();
    assert!(
        xs.iter().all(|x| (1.0..=3.0).contains(x)) && xs.contains(&3.0),
        "{xs:?}"
    );
    let red = &scene.materials[scene.polygons[0].material];
    assert!((red.rho.x - 0.6).abs() < 1e-12 && red.emission.x == 0.0);
    // Rotated 180 degrees about x and lifted to y = 3: it faces down and emits.
    let lamp = &scene.polygons[1];
    assert!(lamp.vertices.iter().all(|v| (v.y - 3.0).abs() < 1e-9));
    let n = radiosity::geom::polygon_area_vector(&lamp.vertices);
    assert!(n.y < 0.0, "the lamp faces down");
    assert_eq!(
        scene.materials[lamp.material].emission.to_array(),
        [5.0, 4.0, 3.0]
    );
    // Camera: at (0, 2, -3) looking down +z; fov 90 across x of a 2:1 film -> 53.13 vertical.
    let cam = scene.camera.unwrap();
    assert_eq!(cam.eye, [0.0, 2.0, -3.0]);
    assert_eq!(cam.look_at, [0.0, 2.0, -2.0]);
    assert!(
        (cam.fov_y_deg - 53.130102).abs() < 1e-4,
        "{}",
        cam.fov_y_deg
    );
    assert_eq!((cam.width, cam.height), (200, 100));
    for needle in ["two-sided", "glass", "missing.obj", "sphere"] {
        assert!(
            w.iter().any(|m| m.contains(needle)),
            "no warning about {needle}"
        );
    }
}

#[test]
fn refuses_malformed_files_naming_the_line() {
    let t = tempfile::tempdir().unwrap();
    let xml = write(
        t.path(),
        "bad.xml",
        "<scene>\n  <shape type=\"obj\">\n</scene>\n",
    );
    let e = load_mitsuba(&xml).unwrap_err().to_string();
    assert!(e.contains("bad.xml:") && e.contains("malformed XML"), "{e}");
    let xml = write(t.path(), "other.xml", "<?xml version=\"1.0\"?><mesh/>");
    let e = load_mitsuba(&xml).unwrap_err().to_string();
    assert!(e.contains("not a Mitsuba scene"), "{e}");
    write(t.path(), "quad.obj", QUAD);
    let xml = write(
        t.path(),
        "bright.xml",
        "<scene>\n<shape type=\"obj\"><string name=\"filename\" value=\"quad.obj\"/>\n<bsdf type=\"diffuse\"><rgb name=\"reflectance\" value=\"1.5\"/></bsdf></shape></scene>",
    );
    let e = load_mitsuba(&xml).unwrap_err().to_string();
    assert!(
        e.contains("bright.xml:3") && e.contains("reflectance"),
        "{e}"
    );
    let xml = write(t.path(), "empty.xml", "<scene></scene>");
    assert!(load_mitsuba(&xml)
        .unwrap_err()
        .to_string()
        .contains("no loadable shapes"));
}

#[test]
fn reads_version_0_4_files_with_lookat_and_flattened_folders() {
    // Mitsuba 0.4 names (toWorld, fovAxis), a lookat camera, and files referred to as
    // data/<name> but stored next to the scene (as the Veach door data set is).
    let t = tempfile::tempdir().unwrap();
    write(t.path(), "quad.obj", QUAD);
    let xml = write(
        t.path(),
        "scene.xml",
        r#"<scene version="0.4.0">
  <sensor type="perspective">
    <float name="fov" value="60"/><string name="fovAxis" value="y"/>
    <transform name="toWorld"><lookat origin="0, 1, 5" target="0, 1, 0" up="0, 1, 0"/></transform>
  </sensor>
  <shape type="obj"><string name="filename" value="data/quad.obj"/>
    <emitter type="area"><spectrum name="radiance" value="10"/></emitter></shape>
</scene>"#,
    );
    let (scene, _) = load_mitsuba(&xml).unwrap();
    assert_eq!(scene.polygons.len(), 1);
    assert_eq!(scene.materials[0].emission.to_array(), [10.0; 3]);
    let cam = scene.camera.unwrap();
    assert_eq!(cam.eye, [0.0, 1.0, 5.0]);
    assert!((cam.look_at[2] - 4.0).abs() < 1e-12, "{cam:?}");
    assert!((cam.fov_y_deg - 60.0).abs() < 1e-9, "{cam:?}");
}

#[test]
fn warnings_inside_two_sided_bsdfs_are_reported_once() {
    // A perfect white inside a twosided wrapper, shared by two shapes: lowered to 0.95, and
    // the user hears it once.
    let t = tempfile::tempdir().unwrap();
    write(t.path(), "quad.obj", QUAD);
    let xml = write(
        t.path(),
        "scene.xml",
        r#"<scene version="2.2.1">
  <bsdf type="twosided" id="White"><bsdf type="diffuse"><rgb name="reflectance" value="1, 1, 1"/></bsdf></bsdf>
  <shape type="obj"><string name="filename" value="quad.obj"/><ref id="White"/></shape>
  <shape type="obj"><string name="filename" value="quad.obj"/><ref id="White"/></shape>
</scene>"#,
    );
    let (scene, warnings) = load_mitsuba(&xml).unwrap();
    assert!(scene.materials.iter().all(|m| m.rho.max_element() <= 0.95));
    let lowered = warnings
        .iter()
        .filter(|w| w.0.contains("lowered to 0.95"))
        .count();
    assert_eq!(lowered, 1, "{warnings:?}");
}

/// A mirror in an MTL (McGuire's mirror Cornell box: Kd 0.01, Ks 0.95, illum 5) renders near
/// black under diffuse transport: the loader says so, once, naming the material; purely diffuse
/// materials get no such warning.
#[test]
fn mtl_materials_diffuse_transport_cannot_represent_are_named() {
    let dir = tempfile::tempdir().unwrap();
    let obj = write(
        dir.path(),
        "m.obj",
        "mtllib m.mtl\nv 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nusemtl mirror\nf 1 2 3\nusemtl glass\nf 1 3 4\nusemtl matte\nf 1 2 4\n",
    );
    write(
        dir.path(),
        "m.mtl",
        "newmtl mirror\nKd 0.01 0.01 0.01\nKs 0.95 0.95 0.95\nillum 5\nnewmtl glass\nKd 0.1 0.1 0.1\nd 0.2\nillum 7\nnewmtl matte\nKd 0.5 0.5 0.5\nKs 0 0 0\nillum 2\n",
    );
    let (_, warnings) = radiosity::scene::obj::load_obj(&obj).unwrap();
    let about = |name: &str| {
        warnings
            .iter()
            .filter(|w| {
                w.0.contains(&format!("material '{name}'")) && w.0.contains("cannot represent")
            })
            .count()
    };
    assert_eq!(about("mirror"), 1, "{warnings:?}");
    assert_eq!(about("glass"), 1, "{warnings:?}");
    assert_eq!(about("matte"), 0, "{warnings:?}");
    assert!(warnings
        .iter()
        .any(|w| w.0.contains("Ks 0.95") && w.0.contains("illum 5")));
    assert!(warnings
        .iter()
        .any(|w| w.0.contains("d 0.2") && w.0.contains("glass: reflection")));
}

/// `point` and `spot` emitters become luminaires: W/sr intensities kept in a radiometric run
/// (candela at 683 lm/W), the spot aimed along its `to_world` +z, its cone from
/// `cutoff_angle` and `beam_width` with Mitsuba's falloff (linear in the angle).
#[test]
fn point_and_spot_emitters_become_luminaires() {
    let t = tempfile::tempdir().unwrap();
    write(t.path(), "quad.obj", QUAD);
    let xml = write(
        t.path(),
        "scene.xml",
        r#"<?xml version="1.0"?>
<scene version="3.0.0">
  <emitter type="point" id="bulb">
    <point name="position" x="0.5" y="2" z="0.5"/>
    <rgb name="intensity" value="10, 5, 2"/>
  </emitter>
  <emitter type="spot" id="spot">
    <transform name="to_world"><lookat origin="0, 3, 0" target="0, 0, 0" up="0, 0, 1"/></transform>
    <rgb name="intensity" value="20"/>
    <float name="cutoff_angle" value="30"/>
    <float name="beam_width" value="20"/>
  </emitter>
  <shape type="obj"><string name="filename" value="quad.obj"/></shape>
</scene>"#,
    );
    let (scene, warnings) = load_mitsuba(&xml).unwrap();
    assert!(
        !warnings.iter().any(|w| w.0.contains("not supported")),
        "{warnings:?}"
    );
    assert_eq!(scene.luminaires.len(), 2);
    let unit = radiosity::scene::luminaire::unit_scale(false);
    let bulb = &scene.luminaires[0];
    assert_eq!(bulb.name, "bulb");
    assert!((bulb.position - glam::DVec3::new(0.5, 2.0, 0.5)).length() < 1e-12);
    let rgb = bulb.color * bulb.candela(glam::DVec3::X) * unit;
    assert!(
        (rgb - glam::DVec3::new(10.0, 5.0, 2.0)).length() < 1e-9,
        "{rgb}"
    );
    let spot = &scene.luminaires[1];
    assert!((spot.position - glam::DVec3::new(0.0, 3.0, 0.0)).length() < 1e-12);
    let w = |deg: f64| {
        let a = deg.to_radians();
        spot.candela(glam::DVec3::new(a.sin(), -a.cos(), 0.0)) * unit
    };
    assert!((w(0.0) - 20.0).abs() < 1e-9);
    assert!((w(19.0) - 20.0).abs() < 1e-9);
    // Mitsuba's falloff: linear in the angle, half-way at 25 degrees.
    assert!((w(25.0) - 10.0).abs() < 1e-9, "{}", w(25.0));
    assert_eq!(w(31.0), 0.0);
}
