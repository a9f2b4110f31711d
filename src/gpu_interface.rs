//! The reflection test of the GPU interface (`vulkan::interface`): every embedded shader's
//! SPIR-V, read with spirq, against what the Rust side declares for it. For each descriptor
//! the shader uses, the set-0 layout the Rust side builds must hold its binding with the same
//! descriptor type, one descriptor, and the shader's stage; each uniform and push-constant
//! block must match its Rust struct member for member (name, offset, size) and in size. Every
//! embedded shader must be listed by some module's `interface()`, and every listing must name
//! a shader, so a new shader or variant cannot go unchecked.

use ash::vk;
use spirq::spirv::ExecutionModel;
use spirq::ty::{DescriptorType, Type};
use spirq::var::Variable;

use crate::vulkan::descriptor::BindingKind;
use crate::vulkan::interface::{gpu_block, BlockLayout, ShaderInterface};
use crate::vulkan::shaders::{names, spirv};

/// Every pipeline's shaders' interfaces, module by module.
fn interfaces() -> Vec<ShaderInterface> {
    let mut all = Vec::new();
    all.extend(crate::volume::gradient::interface());
    all.extend(crate::volume::stacks::interface());
    all.extend(crate::transfer::interface());
    all.extend(crate::probe::interface());
    all.extend(crate::render::skipping::interface());
    all.extend(crate::render::composite::interface());
    all.extend(crate::render::raycast::interface());
    all.extend(crate::render::slicing::interface());
    all.extend(crate::headless::opaque_scene::interface());
    all.extend(crate::headless::roofline::interface());
    all
}

/// What one shader declares and uses, from its SPIR-V.
struct Reflected {
    stage: vk::ShaderStageFlags,
    /// (set, binding, type, count, the resource's type) of every descriptor it uses.
    descriptors: Vec<(u32, u32, DescriptorType, u32, Type)>,
    push: Option<Type>,
}

fn reflect(name: &str) -> Reflected {
    let words = spirv(name).expect("embedded shader");
    let entries = spirq::ReflectConfig::new()
        .spv(words)
        .combine_img_samplers(true)
        .reflect()
        .unwrap_or_else(|e| panic!("{name}: cannot reflect: {e}"));
    assert_eq!(entries.len(), 1, "{name}: one entry point");
    let entry = &entries[0];
    let stage = match entry.exec_model {
        ExecutionModel::Vertex => vk::ShaderStageFlags::VERTEX,
        ExecutionModel::Fragment => vk::ShaderStageFlags::FRAGMENT,
        ExecutionModel::GLCompute => vk::ShaderStageFlags::COMPUTE,
        other => panic!("{name}: unexpected stage {other:?}"),
    };
    let mut reflected = Reflected {
        stage,
        descriptors: Vec::new(),
        push: None,
    };
    for var in &entry.vars {
        match var {
            Variable::Descriptor {
                desc_bind,
                desc_ty,
                ty,
                nbind,
                ..
            } => {
                let (set, binding) = desc_bind.into_inner();
                let d = (set, binding, desc_ty.clone(), *nbind, ty.clone());
                reflected.descriptors.push(d);
            }
            Variable::PushConstant { ty, .. } => {
                assert!(reflected.push.is_none(), "{name}: two push blocks");
                reflected.push = Some(ty.clone());
            }
            _ => {}
        }
    }
    reflected
}

fn kind_matches(kind: BindingKind, ty: &DescriptorType) -> bool {
    matches!(
        (kind, ty),
        (BindingKind::Uniform, DescriptorType::UniformBuffer())
            | (BindingKind::Sampled, DescriptorType::CombinedImageSampler())
            | (BindingKind::StorageBuffer, DescriptorType::StorageBuffer(_))
            | (BindingKind::StorageImage, DescriptorType::StorageImage(_))
    )
}

/// How block `ty` of the SPIR-V differs from its Rust struct `rust` (empty: not at all).
fn block_differences(ty: &Type, rust: &BlockLayout) -> Vec<String> {
    let Type::Struct(block) = ty else {
        return vec![format!("{}: the shader's block is not a struct", rust.name)];
    };
    let mut differences = Vec::new();
    let real: Vec<_> = rust.members.iter().filter(|m| !m.is_padding()).collect();
    if real.len() != block.members.len() {
        differences.push(format!(
            "{}: {} members in Rust, {} in the shader",
            rust.name,
            real.len(),
            block.members.len()
        ));
    }
    for (ours, theirs) in real.iter().zip(&block.members) {
        let name = theirs.name.as_deref();
        if name.is_some_and(|n| n != ours.name) {
            differences.push(format!(
                "{}: member {} is {:?} in the shader",
                rust.name, ours.name, name
            ));
        }
        if theirs.offset != Some(ours.offset) {
            differences.push(format!(
                "{}.{}: offset {} in Rust, {:?} in the shader",
                rust.name, ours.name, ours.offset, theirs.offset
            ));
        }
        if theirs.ty.nbyte() != Some(ours.size) {
            differences.push(format!(
                "{}.{}: {} bytes in Rust, {:?} in the shader",
                rust.name,
                ours.name,
                ours.size,
                theirs.ty.nbyte()
            ));
        }
    }
    let bytes = ty.nbyte().unwrap_or(0);
    // Trailing padding may round a block up (to the range it has always been pushed with),
    // never by a whole vec4 or more.
    let padded = rust.members.last().is_some_and(|m| m.is_padding());
    let fits = if padded {
        rust.size >= bytes && rust.size - bytes < 16
    } else {
        rust.size == bytes
    };
    if !fits {
        differences.push(format!(
            "{}: {} bytes in Rust, {bytes} in the shader",
            rust.name, rust.size
        ));
    }
    differences
}

/// How `shader` differs from what `interface` declares for it, and how many blocks it had.
fn differences(shader: &str, interface: &ShaderInterface) -> (Vec<String>, usize) {
    let reflected = reflect(shader);
    let mut differences = Vec::new();
    let mut blocks = 0;
    for (set, binding, desc_ty, count, ty) in &reflected.descriptors {
        let at = format!("{shader}: set {set}, binding {binding}");
        if *set != 0 {
            differences.push(format!("{at}: only set 0 is bound"));
            continue;
        }
        let Some(&(_, kind)) = interface.bindings.iter().find(|(b, _)| b == binding) else {
            differences.push(format!("{at} ({desc_ty:?}) is not in the Rust layout"));
            continue;
        };
        if !kind_matches(kind, desc_ty) {
            differences.push(format!("{at}: {desc_ty:?} in the shader, {kind:?} in Rust"));
        }
        if *count != 1 {
            differences.push(format!("{at}: {count} descriptors, Rust declares 1"));
        }
        if !interface.stages.contains(reflected.stage) {
            differences.push(format!(
                "{at}: the Rust layout's stages {:?} leave out {:?}",
                interface.stages, reflected.stage
            ));
        }
        if matches!(desc_ty, DescriptorType::UniformBuffer()) {
            match interface.uniforms.iter().find(|(b, _)| b == binding) {
                Some((_, block)) => {
                    blocks += 1;
                    differences.extend(block_differences(ty, block));
                }
                None => differences.push(format!("{at}: no Rust struct for its uniform block")),
            }
        }
    }
    match (&reflected.push, &interface.push) {
        (Some(ty), Some(block)) => {
            blocks += 1;
            differences.extend(block_differences(ty, block));
        }
        (Some(_), None) => differences.push(format!("{shader}: no Rust struct for its push block")),
        (None, _) => {}
    }
    (differences, blocks)
}

#[test]
fn every_shader_matches_its_rust_side() {
    let interfaces = interfaces();
    let shaders: Vec<&str> = names().collect();
    let mut problems = Vec::new();
    for interface in &interfaces {
        if !shaders.iter().any(|s| interface.covers(s)) {
            problems.push(format!("{}: no such embedded shader", interface.shader));
        }
    }
    let (mut checks, mut blocks) = (0, 0);
    for shader in &shaders {
        let covering: Vec<_> = interfaces.iter().filter(|i| i.covers(shader)).collect();
        if covering.is_empty() {
            problems.push(format!("{shader}: no module lists its interface"));
        }
        for interface in covering {
            let (found, checked) = differences(shader, interface);
            problems.extend(found);
            checks += 1;
            blocks += checked;
        }
    }
    assert!(problems.is_empty(), "{}", problems.join("\n"));
    // Coverage, for the record (`cargo test -- --nocapture`).
    println!(
        "{} shaders, {} interface listings, {checks} shader-in-pipeline checks, {blocks} blocks",
        shaders.len(),
        interfaces.len()
    );
}

gpu_block! {
    /// `CastUniforms` with its last member dropped: a drift the test must see.
    struct Drifted {
        eye: [f32; 4],
        right: [f32; 4],
        up: [f32; 4],
        forward: [f32; 4],
        half_extent: [f32; 4],
        near_box: [f32; 4],
        params: [f32; 4],
        shading: [f32; 4],
        light: [f32; 4],
        voxel: [f32; 4],
        spacing: [f32; 4],
        counts: [u32; 4],
        bricks: [u32; 4],
        clip_from_world: [f32; 16],
        box_from_clip: [f32; 16],
    }
}

gpu_block! {
    /// A push block whose members trade places.
    struct Swapped {
        steps_per_pass: u32,
        pass_index: u32,
    }
}

#[test]
fn a_drifted_block_is_caught() {
    use crate::render::bindings::SharedBindings;
    let shader = "raycast/multipass.frag#march";
    let drifted = SharedBindings::interface::<Drifted>(shader, &[]).push::<Swapped>();
    let (found, _) = differences(shader, &drifted);
    let joined = found.join("\n");
    assert!(
        joined.contains("Drifted: 15 members in Rust, 16"),
        "{joined}"
    );
    assert!(
        joined.contains("Swapped: member steps_per_pass"),
        "{joined}"
    );
    // Without the caster's own bindings, the textures it samples are missing from the layout.
    assert!(joined.contains("is not in the Rust layout"), "{joined}");
}
