//! The GPU interface, declared once on the Rust side: uniform and push-constant blocks are
//! `#[repr(C)]` structs that the shaders' blocks mirror member for member (`gpu_block!`),
//! written with `bytemuck` rather than by hand, and each pipeline's descriptor bindings and
//! blocks can be listed as a [`ShaderInterface`]. The crate's reflection test
//! (`src/gpu_interface.rs`) reads every embedded shader's SPIR-V and checks it against these
//! lists, so a shader and its Rust side cannot drift apart unnoticed.
//!
//! std140 and std430 padding is explicit: a padding member's name starts with `_`, has no
//! counterpart in the shader, and keeps every real member at the offset the shader expects.

use ash::vk;

use super::descriptor::BindingKind;

/// One member of a [`Block`]: its name (the shader's, for real members), byte offset and size.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Member {
    pub name: &'static str,
    pub offset: usize,
    pub size: usize,
}

impl Member {
    /// Whether the member only pads (its name starts with `_`): no shader member mirrors it.
    pub fn is_padding(&self) -> bool {
        self.name.starts_with('_')
    }
}

/// A uniform or push-constant block as its shader declares it (declared with `gpu_block!`).
pub trait Block: bytemuck::Pod {
    /// The Rust type's name, for messages.
    const NAME: &'static str;
    /// Its members in declaration order (that is, memory order: the struct is `repr(C)`).
    const MEMBERS: &'static [Member];
}

/// Declares a uniform or push-constant block: a `#[repr(C)]`, `Pod` struct and its
/// [`Block`] impl listing every member's name, offset and size. Fields are `[f32; 4]`,
/// `[u32; 4]`, `[f32; 16]` (a column-major `mat4`), `f32` or `u32`, so that `repr(C)` lays them
/// out as std140/std430 do; padding fields are named `_...`.
macro_rules! gpu_block {
    (
        $(#[$meta:meta])*
        $vis:vis struct $name:ident {
            $($(#[$field_meta:meta])* $field_vis:vis $field:ident : $ty:ty),* $(,)?
        }
    ) => {
        $(#[$meta])*
        #[repr(C)]
        #[derive(Clone, Copy, Debug, Default, PartialEq, bytemuck::Pod, bytemuck::Zeroable)]
        $vis struct $name {
            $($(#[$field_meta])* $field_vis $field: $ty),*
        }

        impl $crate::vulkan::interface::Block for $name {
            const NAME: &'static str = stringify!($name);
            const MEMBERS: &'static [$crate::vulkan::interface::Member] = &[$(
                $crate::vulkan::interface::Member {
                    name: stringify!($field),
                    offset: ::std::mem::offset_of!($name, $field),
                    size: ::std::mem::size_of::<$ty>(),
                }
            ),*];
        }
    };
}
pub(crate) use gpu_block;

/// A [`Block`] type's layout, as a value.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct BlockLayout {
    pub name: &'static str,
    pub size: usize,
    pub members: &'static [Member],
}

impl BlockLayout {
    pub fn of<B: Block>() -> Self {
        Self {
            name: B::NAME,
            size: std::mem::size_of::<B>(),
            members: B::MEMBERS,
        }
    }
}

/// The size of push-constant block `B`, for a pipeline layout's range.
pub fn push_bytes<B: Block>() -> u32 {
    u32::try_from(std::mem::size_of::<B>()).unwrap_or(u32::MAX)
}

/// What the Rust side declares for one shader of a pipeline: the set-0 layout it builds, the
/// stages that layout names, and the blocks it writes.
#[derive(Clone, Debug, PartialEq)]
pub struct ShaderInterface {
    /// An embedded shader ([`super::shaders::names`]), or `path#` for all its variants.
    pub shader: String,
    pub stages: vk::ShaderStageFlags,
    /// Every binding the Rust side may put in set 0 with this shader (the union over the
    /// options it is built with).
    pub bindings: Vec<(u32, BindingKind)>,
    /// The uniform blocks it writes, by binding.
    pub uniforms: Vec<(u32, BlockLayout)>,
    pub push: Option<BlockLayout>,
}

impl ShaderInterface {
    /// `shader` with `bindings` for `stages`, no blocks.
    pub fn new(
        shader: impl Into<String>,
        stages: vk::ShaderStageFlags,
        bindings: &[(u32, BindingKind)],
    ) -> Self {
        Self {
            shader: shader.into(),
            stages,
            bindings: bindings.to_vec(),
            uniforms: Vec::new(),
            push: None,
        }
    }

    /// A compute shader whose binding `i` is `kinds[i]` (as [`super::descriptor::DescriptorSet::new`]).
    pub fn compute(shader: impl Into<String>, kinds: &[BindingKind]) -> Self {
        let numbered: Vec<_> = (0u32..).zip(kinds.iter().copied()).collect();
        Self::new(shader, vk::ShaderStageFlags::COMPUTE, &numbered)
    }

    /// With uniform block `B` at `binding`.
    pub fn uniform<B: Block>(mut self, binding: u32) -> Self {
        self.uniforms.push((binding, BlockLayout::of::<B>()));
        self
    }

    /// With push-constant block `B`.
    pub fn push<B: Block>(mut self) -> Self {
        self.push = Some(BlockLayout::of::<B>());
        self
    }

    /// Whether embedded shader `name` is this one or one of its variants.
    pub fn covers(&self, name: &str) -> bool {
        match self.shader.strip_suffix('#') {
            Some(path) => name.split_once('#').is_some_and(|(p, _)| p == path),
            None => name == self.shader,
        }
    }
}
