//! Compute and graphics pipelines with their layouts, destroyed on drop. Graphics pipelines use
//! dynamic rendering (no render passes) and dynamic viewport and scissor.

use ash::vk;

use super::interface::Block;
use super::retire::Retired;
use super::shaders::ShaderModule;
use super::Context;
use crate::error::{Result, VkContext};

/// A pipeline and its layout.
pub struct Pipeline {
    ctx: Context,
    raw: vk::Pipeline,
    layout: vk::PipelineLayout,
    bind_point: vk::PipelineBindPoint,
    /// Its entry in the context's ledger.
    ledger_id: Option<u64>,
}

/// What a graphics pipeline draws with.
#[derive(Clone, Copy, Debug)]
pub struct GraphicsDesc<'a> {
    pub vertex_shader: &'a str,
    pub fragment_shader: &'a str,
    pub set_layouts: &'a [vk::DescriptorSetLayout],
    pub push_constant_bytes: u32,
    pub topology: vk::PrimitiveTopology,
    /// One blend state per colour attachment, in attachment order.
    pub color_formats: &'a [vk::Format],
    pub blend: vk::PipelineColorBlendAttachmentState,
    pub cull_mode: vk::CullModeFlags,
    pub depth: Option<DepthDesc>,
    /// A stencil attachment and its test; its reference is dynamic state
    /// (`vkCmdSetStencilReference`).
    pub stencil: Option<StencilDesc>,
    /// The fragment shader's specialization constants, `constant_id` 0, 1, .. in order (32
    /// bits each). Choices fixed for a pipeline's life belong here, not in a uniform that a
    /// branch tests: lavapipe 22.3 inlines such uniforms and recompiles the shader on every
    /// draw without freeing the old one (docs/PERFORMANCE.md, "Uniform branches").
    pub fragment_constants: &'a [u32],
    /// Samples per pixel of the attachments (a host's multisampled target's, for a pass onto
    /// it); the fragment shader runs once per pixel and writes every covered sample.
    pub samples: vk::SampleCountFlags,
    /// Depth and stencil attachment formats of a scope the pipeline draws in without testing
    /// or writing them (a host's rendering scope, whose attachments its pipelines must match);
    /// `UNDEFINED` for none. Ignored where `depth` or `stencil` is given.
    pub scope_attachments: [vk::Format; 2],
}

/// A depth attachment: its format, and how fragments test and write it.
#[derive(Clone, Copy, Debug)]
pub struct DepthDesc {
    pub format: vk::Format,
    pub test: bool,
    pub write: bool,
    pub compare: vk::CompareOp,
}

/// A stencil attachment: its format (a stencil-only or combined depth-stencil format), and
/// how fragments, front- and back-facing alike, test and write it against the reference.
#[derive(Clone, Copy, Debug)]
pub struct StencilDesc {
    pub format: vk::Format,
    pub compare: vk::CompareOp,
    /// What a fragment that passes the test writes.
    pub pass: vk::StencilOp,
    pub write_mask: u32,
}

impl<'a> GraphicsDesc<'a> {
    /// Triangles into one colour attachment, no culling, no depth.
    pub fn new(
        vertex_shader: &'a str,
        fragment_shader: &'a str,
        set_layouts: &'a [vk::DescriptorSetLayout],
        color_formats: &'a [vk::Format],
        blend: vk::PipelineColorBlendAttachmentState,
    ) -> Self {
        Self {
            vertex_shader,
            fragment_shader,
            set_layouts,
            push_constant_bytes: 0,
            topology: vk::PrimitiveTopology::TRIANGLE_LIST,
            color_formats,
            blend,
            cull_mode: vk::CullModeFlags::NONE,
            depth: None,
            stencil: None,
            fragment_constants: &[],
            samples: vk::SampleCountFlags::TYPE_1,
            scope_attachments: [vk::Format::UNDEFINED; 2],
        }
    }
}

const MAIN: &std::ffi::CStr = c"main";

/// Specialization constants `constant_id` 0, 1, .. in order, 32 bits each: the map entries and
/// the data a `vk::SpecializationInfo` points at.
fn specialization_parts(constants: &[u32]) -> (Vec<vk::SpecializationMapEntry>, Vec<u8>) {
    let entries = (0u32..)
        .zip(constants)
        .map(|(id, _)| {
            vk::SpecializationMapEntry::default()
                .constant_id(id)
                .offset(id * 4)
                .size(4)
        })
        .collect();
    let bytes = constants.iter().flat_map(|c| c.to_ne_bytes()).collect();
    (entries, bytes)
}

impl Pipeline {
    pub fn compute(
        ctx: &Context,
        shader: &str,
        set_layouts: &[vk::DescriptorSetLayout],
        push_constant_bytes: u32,
    ) -> Result<Self> {
        Self::compute_specialized(ctx, shader, set_layouts, push_constant_bytes, &[])
    }

    /// A compute pipeline with specialization constants `constant_id` 0, 1, .. (32 bits
    /// each): sizes a shader's loops take from them are fixed when the driver compiles it.
    pub fn compute_specialized(
        ctx: &Context,
        shader: &str,
        set_layouts: &[vk::DescriptorSetLayout],
        push_constant_bytes: u32,
        constants: &[u32],
    ) -> Result<Self> {
        let layout = create_layout(
            ctx,
            set_layouts,
            push_constant_bytes,
            vk::ShaderStageFlags::COMPUTE,
        )?;
        let mut pipeline = Self {
            ctx: ctx.clone(),
            raw: vk::Pipeline::null(),
            layout,
            bind_point: vk::PipelineBindPoint::COMPUTE,
            ledger_id: None,
        };
        let module = ShaderModule::new(ctx, shader)?;
        let (constant_entries, constant_bytes) = specialization_parts(constants);
        let specialization = vk::SpecializationInfo::default()
            .map_entries(&constant_entries)
            .data(&constant_bytes);
        let stage = vk::PipelineShaderStageCreateInfo::default()
            .stage(vk::ShaderStageFlags::COMPUTE)
            .module(module.raw)
            .name(MAIN)
            .specialization_info(&specialization);
        let info = [vk::ComputePipelineCreateInfo::default()
            .stage(stage)
            .layout(layout)];
        // SAFETY: valid device, module and layout.
        pipeline.raw = unsafe {
            ctx.device()
                .create_compute_pipelines(ctx.shared.pipeline_cache, &info, None)
        }
        .map_err(|(_, result)| result)
        .vk("vkCreateComputePipelines")?[0];
        ctx.set_name(pipeline.raw, shader);
        let mut name = shader.to_owned();
        if !constants.is_empty() {
            name.push_str(&format!(" {constants:?}"));
        }
        pipeline.ledger_id = Some(ctx.lock_ledger()?.add_pipeline(name));
        Ok(pipeline)
    }

    pub fn graphics(ctx: &Context, desc: &GraphicsDesc<'_>) -> Result<Self> {
        let layout = create_layout(
            ctx,
            desc.set_layouts,
            desc.push_constant_bytes,
            vk::ShaderStageFlags::VERTEX | vk::ShaderStageFlags::FRAGMENT,
        )?;
        let mut pipeline = Self {
            ctx: ctx.clone(),
            raw: vk::Pipeline::null(),
            layout,
            bind_point: vk::PipelineBindPoint::GRAPHICS,
            ledger_id: None,
        };
        let vertex = ShaderModule::new(ctx, desc.vertex_shader)?;
        let fragment = ShaderModule::new(ctx, desc.fragment_shader)?;
        let (constant_entries, constant_bytes) = specialization_parts(desc.fragment_constants);
        let specialization = vk::SpecializationInfo::default()
            .map_entries(&constant_entries)
            .data(&constant_bytes);
        let stages = [
            vk::PipelineShaderStageCreateInfo::default()
                .stage(vk::ShaderStageFlags::VERTEX)
                .module(vertex.raw)
                .name(MAIN),
            vk::PipelineShaderStageCreateInfo::default()
                .stage(vk::ShaderStageFlags::FRAGMENT)
                .module(fragment.raw)
                .name(MAIN)
                .specialization_info(&specialization),
        ];
        let vertex_input = vk::PipelineVertexInputStateCreateInfo::default();
        let input_assembly =
            vk::PipelineInputAssemblyStateCreateInfo::default().topology(desc.topology);
        let viewport = vk::PipelineViewportStateCreateInfo::default()
            .viewport_count(1)
            .scissor_count(1);
        let rasterization = vk::PipelineRasterizationStateCreateInfo::default()
            .polygon_mode(vk::PolygonMode::FILL)
            .cull_mode(desc.cull_mode)
            .front_face(vk::FrontFace::COUNTER_CLOCKWISE)
            .line_width(1.0);
        let multisample =
            vk::PipelineMultisampleStateCreateInfo::default().rasterization_samples(desc.samples);
        let attachments = vec![desc.blend; desc.color_formats.len()];
        let blend = vk::PipelineColorBlendStateCreateInfo::default().attachments(&attachments);
        let mut depth_stencil =
            desc.depth
                .map_or_else(vk::PipelineDepthStencilStateCreateInfo::default, |d| {
                    vk::PipelineDepthStencilStateCreateInfo::default()
                        .depth_test_enable(d.test)
                        .depth_write_enable(d.write)
                        .depth_compare_op(d.compare)
                });
        let mut dynamic_states = vec![vk::DynamicState::VIEWPORT, vk::DynamicState::SCISSOR];
        if let Some(stencil) = desc.stencil {
            let face = vk::StencilOpState::default()
                .fail_op(vk::StencilOp::KEEP)
                .pass_op(stencil.pass)
                .depth_fail_op(vk::StencilOp::KEEP)
                .compare_op(stencil.compare)
                .compare_mask(u32::MAX)
                .write_mask(stencil.write_mask);
            depth_stencil = depth_stencil
                .stencil_test_enable(true)
                .front(face)
                .back(face);
            dynamic_states.push(vk::DynamicState::STENCIL_REFERENCE);
        }
        let dynamic = vk::PipelineDynamicStateCreateInfo::default().dynamic_states(&dynamic_states);
        let mut rendering = vk::PipelineRenderingCreateInfo::default()
            .color_attachment_formats(desc.color_formats)
            .depth_attachment_format(desc.depth.map_or(desc.scope_attachments[0], |d| d.format))
            .stencil_attachment_format(
                desc.stencil.map_or(desc.scope_attachments[1], |s| s.format),
            );
        let info = [vk::GraphicsPipelineCreateInfo::default()
            .stages(&stages)
            .vertex_input_state(&vertex_input)
            .input_assembly_state(&input_assembly)
            .viewport_state(&viewport)
            .rasterization_state(&rasterization)
            .multisample_state(&multisample)
            .color_blend_state(&blend)
            .depth_stencil_state(&depth_stencil)
            .dynamic_state(&dynamic)
            .layout(layout)
            .push_next(&mut rendering)];
        // SAFETY: valid device, modules and layout; everything lives until the call returns.
        pipeline.raw = unsafe {
            ctx.device()
                .create_graphics_pipelines(ctx.shared.pipeline_cache, &info, None)
        }
        .map_err(|(_, result)| result)
        .vk("vkCreateGraphicsPipelines")?[0];
        ctx.set_name(pipeline.raw, desc.fragment_shader);
        // Named by its shaders and, where it has them, its fragment constants.
        let mut name = format!("{} + {}", desc.vertex_shader, desc.fragment_shader);
        if !desc.fragment_constants.is_empty() {
            name.push_str(&format!(" {:?}", desc.fragment_constants));
        }
        pipeline.ledger_id = Some(ctx.lock_ledger()?.add_pipeline(name));
        Ok(pipeline)
    }

    pub fn raw(&self) -> vk::Pipeline {
        self.raw
    }

    pub fn layout(&self) -> vk::PipelineLayout {
        self.layout
    }

    /// Binds the pipeline and `sets` (from set 0).
    ///
    /// # Safety
    /// `cmd` must be recording on this pipeline's device, and the sets must match the layout.
    pub unsafe fn bind(&self, cmd: vk::CommandBuffer, sets: &[vk::DescriptorSet]) {
        let device = self.ctx.device();
        // SAFETY: upheld by the caller.
        unsafe {
            device.cmd_bind_pipeline(cmd, self.bind_point, self.raw);
            if !sets.is_empty() {
                device.cmd_bind_descriptor_sets(cmd, self.bind_point, self.layout, 0, sets, &[]);
            }
        }
    }

    /// Pushes `block` as push constants at offset 0, for every stage of the layout.
    ///
    /// # Safety
    /// `cmd` must be recording with this pipeline bound, and `block` fit the declared range.
    pub unsafe fn push_constants<B: Block>(&self, cmd: vk::CommandBuffer, block: &B) {
        let stages = match self.bind_point {
            vk::PipelineBindPoint::COMPUTE => vk::ShaderStageFlags::COMPUTE,
            _ => vk::ShaderStageFlags::VERTEX | vk::ShaderStageFlags::FRAGMENT,
        };
        // SAFETY: upheld by the caller.
        unsafe {
            self.ctx.device().cmd_push_constants(
                cmd,
                self.layout,
                stages,
                0,
                bytemuck::bytes_of(block),
            )
        };
    }
}

fn create_layout(
    ctx: &Context,
    set_layouts: &[vk::DescriptorSetLayout],
    push_constant_bytes: u32,
    stages: vk::ShaderStageFlags,
) -> Result<vk::PipelineLayout> {
    let ranges = [vk::PushConstantRange::default()
        .stage_flags(stages)
        .offset(0)
        .size(push_constant_bytes)];
    let ranges: &[vk::PushConstantRange] = if push_constant_bytes == 0 {
        &[]
    } else {
        &ranges
    };
    let info = vk::PipelineLayoutCreateInfo::default()
        .set_layouts(set_layouts)
        .push_constant_ranges(ranges);
    // SAFETY: valid device and create info.
    unsafe { ctx.device().create_pipeline_layout(&info, None) }.vk("vkCreatePipelineLayout")
}

impl Drop for Pipeline {
    fn drop(&mut self) {
        // Destroyed once no frame in flight can bind it (`retire`).
        let raw = (self.raw != vk::Pipeline::null()).then_some(Retired::Pipeline(self.raw));
        let handles = raw
            .into_iter()
            .chain([Retired::PipelineLayout(self.layout)])
            .chain(self.ledger_id.map(Retired::LedgerPipeline))
            .collect();
        self.ctx.retire(handles);
    }
}

/// Viewport and scissor covering `area`, set dynamically.
///
/// # Safety
/// `cmd` must be recording on `device`.
pub unsafe fn cmd_set_viewport(device: &ash::Device, cmd: vk::CommandBuffer, area: vk::Rect2D) {
    let viewport = vk::Viewport {
        x: area.offset.x as f32,
        y: area.offset.y as f32,
        width: area.extent.width as f32,
        height: area.extent.height as f32,
        min_depth: 0.0,
        max_depth: 1.0,
    };
    let scissor = area;
    // SAFETY: upheld by the caller.
    unsafe {
        device.cmd_set_viewport(cmd, 0, &[viewport]);
        device.cmd_set_scissor(cmd, 0, &[scissor]);
    }
}
