//! Criterion benches of the inner loops: a shadow ray through the Cornell box BVH, the analytic
//! point-to-polygon kernel, and one form-factor row per method at about 1000 patches.
//! Run with `cargo bench -p radiosity`; `radiosity bench` prints the whole-stage tables.

use criterion::{black_box, criterion_group, criterion_main, Criterion};
use glam::{DVec3, Vec3};
use radiosity::accel::Bvh;
use radiosity::formfactor::{analytic, Context, Method};
use radiosity::mesh::{self, Subdivision};
use radiosity::scene::builtin;

fn benches(c: &mut Criterion) {
    let (scene, _) = builtin::cornell_box().validate().unwrap();
    let bvh = Bvh::build(&mesh::triangulate(&scene));
    c.bench_function("bvh occluded, floor to ceiling past the tall block", |b| {
        b.iter(|| {
            bvh.occluded(
                black_box(Vec3::new(0.3, 0.001, 0.3)),
                black_box(Vec3::new(0.1, 0.54, 0.1)),
                0.0,
                1.0,
            )
        })
    });
    let rect = [
        DVec3::new(0.0, 0.0, 1.0),
        DVec3::new(1.0, 0.0, 1.0),
        DVec3::new(1.0, 1.0, 1.0),
        DVec3::new(0.0, 1.0, 1.0),
    ];
    c.bench_function("point-to-polygon form factor (quad)", |b| {
        b.iter(|| analytic::point_to_polygon(black_box(DVec3::new(0.2, 0.3, 0.0)), DVec3::Z, &rect))
    });
    let mesh = mesh::discretize(&scene, Subdivision::Budget(1000)).unwrap();
    let (lo, hi) = scene.bounds();
    let ctx = Context {
        mesh: &mesh,
        occluders: &bvh,
        scale: (hi - lo).length(),
        seed: 1,
        two_sided: false,
    };
    let mut row = vec![0f32; mesh.patches.len()];
    for method in [Method::RAYCAST, Method::HEMICUBE] {
        let mut scratch = method.scratch();
        c.bench_function(
            &format!(
                "form-factor row, {method:?}, {} patches",
                mesh.patches.len()
            ),
            |b| b.iter(|| method.row(&ctx, black_box(17), &mut row, &mut scratch)),
        );
    }
}

criterion_group!(core, benches);
criterion_main!(core);
