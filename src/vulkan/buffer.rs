//! Buffers with their gpu-allocator memory, freed on drop.

use ash::vk;
use gpu_allocator::vulkan::{Allocation, AllocationCreateDesc, AllocationScheme};
use gpu_allocator::MemoryLocation;

use super::ledger::{ResourceEntry, ResourceKind, Role};
use super::retire::Retired;
use super::Context;
use crate::error::{Error, Result, VkContext};

/// What a buffer is for and where it lives.
#[derive(Clone, Copy, Debug)]
pub struct BufferDesc {
    pub size: u64,
    pub usage: vk::BufferUsageFlags,
    pub location: MemoryLocation,
    /// What it is for, in the resource report (default: staging).
    pub role: Role,
}

impl BufferDesc {
    pub fn role(mut self, role: Role) -> Self {
        self.role = role;
        self
    }

    /// A host-visible buffer the CPU writes and the GPU reads (staging, uniforms).
    pub fn upload(size: u64, usage: vk::BufferUsageFlags) -> Self {
        Self {
            size,
            usage,
            location: MemoryLocation::CpuToGpu,
            role: Role::Staging,
        }
    }

    /// A host-visible buffer the GPU writes and the CPU reads back.
    pub fn readback(size: u64, usage: vk::BufferUsageFlags) -> Self {
        Self {
            size,
            usage,
            location: MemoryLocation::GpuToCpu,
            role: Role::Staging,
        }
    }
}

/// A buffer and its memory.
pub struct Buffer {
    ctx: Context,
    raw: vk::Buffer,
    allocation: Option<Allocation>,
    desc: BufferDesc,
    /// Its entry in the context's ledger.
    ledger_id: Option<u64>,
}

impl Buffer {
    pub fn new(ctx: &Context, desc: BufferDesc, name: &str) -> Result<Self> {
        let device = ctx.device();
        let info = vk::BufferCreateInfo::default()
            .size(desc.size.max(1))
            .usage(desc.usage)
            .sharing_mode(vk::SharingMode::EXCLUSIVE);
        // SAFETY: valid device and create info.
        let raw = unsafe { device.create_buffer(&info, None) }.vk("vkCreateBuffer")?;
        // SAFETY: `raw` was just created on this device.
        let requirements = unsafe { device.get_buffer_memory_requirements(raw) };
        let allocated = ctx
            .check_budget(&format!("the buffer `{name}`"), requirements.size)
            .and_then(|()| ctx.lock_allocator())
            .and_then(|mut allocator| {
                allocator
                    .allocate(&AllocationCreateDesc {
                        name,
                        requirements,
                        location: desc.location,
                        linear: true,
                        allocation_scheme: AllocationScheme::GpuAllocatorManaged,
                    })
                    .map_err(|source| Error::Allocation {
                        what: "buffer",
                        source,
                    })
            });
        let allocation = match allocated {
            Ok(a) => a,
            Err(e) => {
                // SAFETY: the buffer is unused.
                unsafe { device.destroy_buffer(raw, None) };
                return Err(e);
            }
        };
        let mut buffer = Self {
            ctx: ctx.clone(),
            raw,
            allocation: Some(allocation),
            desc,
            ledger_id: None,
        };
        if let Some(a) = &buffer.allocation {
            // SAFETY: memory and offset come from an allocation that fits the requirements.
            unsafe { device.bind_buffer_memory(raw, a.memory(), a.offset()) }
                .vk("vkBindBufferMemory")?;
        }
        buffer.ledger_id = Some(ctx.lock_ledger()?.add_resource(ResourceEntry {
            role: desc.role,
            label: name.to_owned(),
            kind: ResourceKind::Buffer,
            format: None,
            extent: vec![desc.size],
            bytes: requirements.size,
        }));
        ctx.set_name(raw, name);
        Ok(buffer)
    }

    pub fn raw(&self) -> vk::Buffer {
        self.raw
    }

    pub fn usage(&self) -> vk::BufferUsageFlags {
        self.desc.usage
    }

    pub fn size(&self) -> u64 {
        self.desc.size
    }

    /// The mapped bytes of a host-visible buffer.
    pub fn mapped(&self) -> Result<&[u8]> {
        self.allocation
            .as_ref()
            .and_then(Allocation::mapped_slice)
            .map(|s| &s[..self.desc.size as usize])
            .ok_or_else(|| Error::invalid("buffer is not host-visible"))
    }

    /// The mapped bytes of a host-visible buffer, writable.
    pub fn mapped_mut(&mut self) -> Result<&mut [u8]> {
        let size = self.desc.size as usize;
        self.allocation
            .as_mut()
            .and_then(Allocation::mapped_slice_mut)
            .map(|s| &mut s[..size])
            .ok_or_else(|| Error::invalid("buffer is not host-visible"))
    }

    /// A host-visible uniform buffer of `role` holding `block` (a uniform block that does not
    /// change per frame).
    pub fn uniform_holding<T: bytemuck::Pod>(
        ctx: &Context,
        block: &T,
        (role, name): (Role, &str),
    ) -> Result<Self> {
        let size = std::mem::size_of::<T>() as u64;
        let desc = BufferDesc::upload(size, vk::BufferUsageFlags::UNIFORM_BUFFER).role(role);
        let mut buffer = Self::new(ctx, desc, name)?;
        buffer.write(bytemuck::bytes_of(block))?;
        Ok(buffer)
    }

    /// Copies `bytes` to the start of a host-visible buffer.
    pub fn write(&mut self, bytes: &[u8]) -> Result<()> {
        let mapped = self.mapped_mut()?;
        let target = mapped
            .get_mut(..bytes.len())
            .ok_or_else(|| Error::invalid("write larger than the buffer"))?;
        target.copy_from_slice(bytes);
        Ok(())
    }
}

impl Drop for Buffer {
    fn drop(&mut self) {
        // Destroyed once no frame in flight can name it (`retire`).
        let handles = [Retired::Buffer(self.raw)]
            .into_iter()
            .chain(self.allocation.take().map(Retired::Memory))
            .chain(self.ledger_id.map(Retired::LedgerResource))
            .collect();
        self.ctx.retire(handles);
    }
}
