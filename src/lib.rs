//! # dvr: a Vulkan-native direct volume renderer
//!
//! The classic direct-volume-rendering techniques on the GPU, each approximating the optical
//! model stated in `docs/MODEL.md` (our account of the contract shared with other implementations), with an exact CPU reference ([`reference`](mod@reference)) to measure
//! them against.
//!
//! Layout (docs/ARCHITECTURE.md: the floors, and which way imports run):
//! - [`vulkan`]: thin Vulkan plumbing (context, memory, images, barriers, pipelines). The
//!   context is either created by the library or borrowed from a host engine.
//! - [`volume`], [`transfer`]: data on the CPU and its GPU textures.
//! - [`render`]: the [`render::Renderer`] contract, one method per module, recording into a
//!   host's frame (docs/EMBEDDING.md).
//! - [`headless`]: the driver above the renderers and the scene file: a scene's volume loaded
//!   after the device checks, its renderer built, one frame rendered, timed and read back.
//! - [`model`]: the optical model's vocabulary (compositing, classification, sampling,
//!   shading, shadow light, methods), shared by the scene parser, renderers and reference.
//! - [`camera`], [`scene`], [`output`]: the contract's camera, scene file and image encodings.
//! - [`view`], [`opaque`]: a host's matrices as box-space rays; opaque quads (docs/MODEL.md §9).
//! - [`testing`]: headless image tests: load PNG/EXR, compare as the Vulkan CTS does.
//!
//! The experiments behind `dvr bench` and `dvr sweep` (timings, sweeps, plots, the course's
//! table) are the `dvr` binary's own (`src/bin/dvr/bench/`), built on this library's
//! [`headless`] driver.
//!
//! Features: `cli` (default) builds the `dvr` binary, with the crates only it needs (clap,
//! plotters, indicatif, dirs, signal-hook); the library needs none of them. A host embedding
//! the renderers can depend on `dvr` with `default-features = false`.

pub mod camera;
pub mod error;
pub mod headless;
pub mod input;
pub mod model;
pub mod opaque;
pub mod output;
pub mod probe;
pub mod reference;
pub mod render;
pub mod scene;
pub mod target;
pub mod testing;
pub mod transfer;
pub mod view;
pub mod volume;
pub mod vulkan;

#[cfg(test)]
mod gpu_interface;

pub use error::{Error, Result};

/// The `ash` this crate is built against. Hosts should use this one (or the same version) so
/// the handles they lend through [`vulkan::HostHandles`] are the same types.
pub use ash;
/// The `glam` this crate is built against: [`view::View`] takes a host's matrices as
/// `glam::DMat4`, so a host builds them with this one (glam 0.34: `DMat4::look_at_rh`,
/// `DMat4::perspective_infinite_reverse_rh`, ...) rather than guessing its version.
pub use glam;
/// The `gpu-allocator` this crate is built against. Hosts sharing their allocator should use
/// this one (or the same version) so the `Allocator` they lend is the same type.
pub use gpu_allocator;
