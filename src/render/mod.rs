//! The renderers, one method per module.

pub mod blend;
pub mod slice3d;
pub mod offscreen;
