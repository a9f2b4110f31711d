//! What the library holds on the device, while it holds it: each [`super::Image`] and
//! [`super::Buffer`] enters its [`Role`] (one vocabulary for every report), format, extent and
//! memory requirement when it is made and leaves when it is dropped, and each
//! [`super::pipeline::Pipeline`] its shaders. [`super::Context::resources`] reads it as a
//! [`ResourceReport`] (`dvr render --report`, `dvr bench --json`), and the memory budget is
//! checked against it before every allocation ([`super::Context::check_budget`]).

use std::collections::{BTreeMap, BTreeSet};

use ash::vk;

/// What a resource is for: the names of the report's vocabulary (docs/MODEL.md, "What a scene
/// builds").
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum Role {
    /// The scalar volume.
    Volume,
    /// The transfer function's lookup table.
    TransferTable,
    /// The ray caster's per-step opacity table, derived from the transfer table.
    StepTable,
    /// Precomputed gradients.
    GradientVolume,
    /// Half-angle slicing's light buffer.
    LightBuffer,
    /// Empty-space skipping's bricks: min/max, visibility, distances.
    BrickGrid,
    /// The voxels classified before interpolation.
    ClassifiedVolume,
    /// The pre-integration table.
    PreintegrationTable,
    /// Object-aligned slicing's three stacks.
    SliceStacks,
    /// Images a method renders through on the way to the target (a MIP or `under` slicing
    /// intermediate, multipass ray textures, a stencil).
    IntermediateTarget,
    /// Host-visible buffers that carry uploads and read-backs.
    Staging,
    /// Per-frame uniform buffers.
    Uniforms,
    /// The colour target, and the host depth, where the library owns them (headless).
    Target,
    /// The headless host's `[[opaque]]` quads.
    OpaqueGeometry,
    /// A bricked volume's pool of bricks (a 3D atlas of slots).
    BrickPool,
    /// A bricked volume's page tables: each brick's slot in the pool.
    PageTable,
    /// The device-precision probe's buffers.
    Probe,
    /// One-texel images bound where a binding has nothing to bind (no host depth, no
    /// classified volume): valid bindings the shaders never read.
    Placeholder,
}

impl Role {
    pub const ALL: [Role; 18] = [
        Self::Volume,
        Self::TransferTable,
        Self::StepTable,
        Self::GradientVolume,
        Self::LightBuffer,
        Self::BrickGrid,
        Self::ClassifiedVolume,
        Self::PreintegrationTable,
        Self::SliceStacks,
        Self::IntermediateTarget,
        Self::Staging,
        Self::Uniforms,
        Self::Target,
        Self::OpaqueGeometry,
        Self::BrickPool,
        Self::PageTable,
        Self::Probe,
        Self::Placeholder,
    ];

    /// The report's name.
    pub fn name(self) -> &'static str {
        match self {
            Self::Volume => "volume",
            Self::TransferTable => "transfer_table",
            Self::StepTable => "step_table",
            Self::GradientVolume => "gradient_volume",
            Self::LightBuffer => "light_buffer",
            Self::BrickGrid => "brick_grid",
            Self::ClassifiedVolume => "classified_volume",
            Self::PreintegrationTable => "preintegration_table",
            Self::SliceStacks => "slice_stacks",
            Self::IntermediateTarget => "intermediate_target",
            Self::Staging => "staging",
            Self::Uniforms => "uniforms",
            Self::Target => "target",
            Self::OpaqueGeometry => "opaque_geometry",
            Self::BrickPool => "brick_pool",
            Self::PageTable => "page_table",
            Self::Probe => "probe",
            Self::Placeholder => "placeholder",
        }
    }
}

/// An image or a buffer.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ResourceKind {
    Image,
    Buffer,
}

/// One live resource.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct ResourceEntry {
    pub role: Role,
    /// The object's own name (its debug-utils name), e.g. `slice stack x`.
    pub label: String,
    pub kind: ResourceKind,
    /// An image's format; `None` for a buffer.
    pub format: Option<vk::Format>,
    /// An image's width, height, depth (and layers, for an array); a buffer's length.
    pub extent: Vec<u64>,
    /// The memory requirement's size.
    pub bytes: u64,
}

/// What a context holds: resources in the order they were made, pipelines by name.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct ResourceReport {
    pub resources: Vec<ResourceEntry>,
    pub pipelines: Vec<String>,
}

impl ResourceReport {
    pub fn total_bytes(&self) -> u64 {
        self.resources.iter().map(|r| r.bytes).sum()
    }

    /// The roles present.
    pub fn roles(&self) -> BTreeSet<Role> {
        self.resources.iter().map(|r| r.role).collect()
    }

    /// Bytes held in `role`.
    pub fn bytes_of(&self, role: Role) -> u64 {
        self.resources
            .iter()
            .filter(|r| r.role == role)
            .map(|r| r.bytes)
            .sum()
    }

    /// `{"resources": [{"name", "kind", "format", "extent", "bytes"}..], "pipelines": [..],
    /// "total_bytes"}`; `name` is the role, `label` the object's own name.
    pub fn to_json(&self) -> serde_json::Value {
        let resources: Vec<serde_json::Value> = self
            .resources
            .iter()
            .map(|r| {
                serde_json::json!({
                    "name": r.role.name(),
                    "label": r.label,
                    "kind": match r.kind {
                        ResourceKind::Image => "image",
                        ResourceKind::Buffer => "buffer",
                    },
                    "format": r.format.map(|f| format!("{f:?}")),
                    "extent": r.extent,
                    "bytes": r.bytes,
                })
            })
            .collect();
        serde_json::json!({
            "resources": resources,
            "pipelines": self.pipelines,
            "total_bytes": self.total_bytes(),
        })
    }
}

/// The live entries of one context.
#[derive(Debug, Default)]
pub(crate) struct Ledger {
    next: u64,
    resources: BTreeMap<u64, ResourceEntry>,
    pipelines: BTreeMap<u64, String>,
}

impl Ledger {
    pub(crate) fn add_resource(&mut self, entry: ResourceEntry) -> u64 {
        self.next += 1;
        self.resources.insert(self.next, entry);
        self.next
    }

    pub(crate) fn remove_resource(&mut self, id: u64) {
        self.resources.remove(&id);
    }

    pub(crate) fn add_pipeline(&mut self, name: String) -> u64 {
        self.next += 1;
        self.pipelines.insert(self.next, name);
        self.next
    }

    pub(crate) fn remove_pipeline(&mut self, id: u64) {
        self.pipelines.remove(&id);
    }

    /// Bytes of every live resource.
    pub(crate) fn allocated(&self) -> u64 {
        self.resources.values().map(|r| r.bytes).sum()
    }

    pub(crate) fn report(&self) -> ResourceReport {
        let mut pipelines: Vec<String> = self.pipelines.values().cloned().collect();
        pipelines.sort();
        pipelines.dedup();
        ResourceReport {
            resources: self.resources.values().cloned().collect(),
            pipelines,
        }
    }
}
