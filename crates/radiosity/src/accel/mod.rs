//! Ray casting: a bounding volume hierarchy over triangles, with the two queries radiosity
//! needs: any-hit occlusion of a segment (shadow rays, early exit) and closest hit (camera rays,
//! probes).
//!
//! Build: binned surface area heuristic (32 bins per axis, Wald 2007 "On fast
//! construction of SAH-based bounding volume hierarchies"), leaves of up to 4 triangles
//! (`binary.rs`), then collapsed into the 8-wide [`Bvh`] (`bvh.rs`) whose nodes test eight
//! child boxes with SIMD.
//! Traversal: iterative with a small stack, early exit for occlusion, nearest child first for
//! closest hit. Triangle test (`triangle.rs`): watertight (Woop, Benthin and Wald 2013) in f32,
//! so rays through shared edges and vertices never slip between triangles. `rays.rs`: the
//! benchmark ray distribution and the ray-file format.
//! Invariants (checked by [`Bvh::validate`]): every node's box contains its children's boxes
//! and triangles, and every triangle is reachable exactly once.

mod binary;
mod bvh;
pub mod rays;
mod triangle;

pub use binary::BinaryBvh;
pub use bvh::{Bvh, Segment, IN_FLIGHT};
pub use triangle::Hit;
