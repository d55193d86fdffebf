//! Triangle meshes of the unit sphere for polygon glyphs.
//!
//! [`repulsion_sphere`] spreads an antipodally symmetric set of points evenly
//! over the sphere by electrostatic repulsion (in the manner of DIPY's
//! `disperse_charges`) and triangulates them with the convex hull from
//! [`hull`]. Glyph shapes are then obtained by scaling each vertex.

pub mod hull;
pub mod repulsion;
pub mod vertex_cache;

pub use repulsion::{repulsion_sphere, MeshError, SphereMesh};
