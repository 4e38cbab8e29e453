//! Patch meshes: no cracks in the smooth interpolation across T-junctions, patch budgets, and
//! area preservation.

mod common;
use common::*;
use glam::DVec3;
use radiosity::mesh::{self, Subdivision};
use radiosity::solve::Solution;

fn fake_solution(n: usize) -> Solution {
    // A deliberately rough per-patch field: interpolation must still be continuous.
    let radiosity: Vec<DVec3> = (0..n)
        .map(|i| DVec3::splat(((i * 7919) % 97) as f64 + 1.0))
        .collect();
    Solution {
        irradiance: radiosity.clone(),
        radiosity,
        iterations: 0,
        residual: 0.0,
        escaped_w: DVec3::ZERO,
        back_absorbed_w: DVec3::ZERO,
        unshot_w: DVec3::ZERO,
        ambient: DVec3::ZERO,
    }
}

#[test]
fn no_cracks_across_t_junctions() {
    // Two coplanar rectangles sharing the edge x = 1 (for y in 0..0.7) with different grids.
    let a = rect(DVec3::ZERO, DVec3::X, DVec3::Y);
    let b = rect(DVec3::new(1.0, 0.0, 0.0), DVec3::X * 0.5, DVec3::Y * 0.7);
    let p = prepare(scene_of(vec![a, b], 0.5, 1.0), Subdivision::PatchSize(0.3));
    assert!(!p.mesh.anchors.is_empty(), "the grids meet at T-junctions");
    let sol = fake_solution(p.mesh.patches.len());
    // The node interpolation is what the anchors keep continuous (the smooth display then
    // shifts each patch to keep its mean, which steps where the field jumps as this one does).
    let nodes = &p.mesh.node_values(&sol.radiosity);
    let mut worst: f64 = 0.0;
    for k in 1..70 {
        let y = k as f64 * 0.01;
        let at = |x: f64| node_interpolation_at(&p.mesh, nodes, DVec3::new(x, y, 0.0), DVec3::Z);
        let (left, right) = (at(1.0 - 1e-7).unwrap(), at(1.0 + 1e-7).unwrap());
        assert_ne!(left.0, right.0);
        worst = worst.max((left.1 - right.1).abs().max_element() / left.1.x);
    }
    eprintln!("largest jump across the shared edge: {worst:.2e}");
    assert!(worst < 1e-4, "crack across the T-junction edge: {worst}");
}

#[test]
fn cornell_box_nodes_are_shared_and_area_is_kept() {
    let (scene, _) = radiosity::scene::builtin::cornell_box().validate().unwrap();
    for n in [50, 1000, 4000] {
        let m = mesh::discretize(&scene, Subdivision::Budget(n)).unwrap();
        let got = m.patches.len() as f64;
        assert!(
            got >= n as f64 * 0.8 && got <= n as f64 * 1.25,
            "budget {n}: {got} patches"
        );
        // Equal up to the measured box's slightly non-planar quads (split into triangles,
        // whose area exceeds the projected Newell area by a few parts in 1e5).
        let rel = (m.total_area() - scene.total_area()).abs() / scene.total_area();
        assert!(rel < 1e-4, "area changed by {rel}");
        // Inside a grid, corners are shared: far fewer nodes than 4 per patch.
        eprintln!(
            "budget {n}: {got} patches, {} nodes, {} anchors",
            m.nodes.len(),
            m.anchors.len()
        );
        if n >= 1000 {
            assert!(
                (m.nodes.len() as f64) < 2.0 * got,
                "{} nodes for {got} patches",
                m.nodes.len()
            );
        }
    }
}
