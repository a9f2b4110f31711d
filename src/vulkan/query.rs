//! Timestamp queries: GPU time between points of a command buffer.

use ash::vk;

use super::retire::Retired;
use super::Context;
use crate::error::{Error, Result, VkContext};

/// A pool of `count` timestamps.
pub struct TimestampQueries {
    ctx: Context,
    pool: vk::QueryPool,
    count: u32,
}

impl TimestampQueries {
    pub fn new(ctx: &Context, count: u32) -> Result<Self> {
        if ctx.limits().timestamp_compute_and_graphics == 0 {
            return Err(Error::invalid("the device has no timestamps on its queue"));
        }
        let info = vk::QueryPoolCreateInfo::default()
            .query_type(vk::QueryType::TIMESTAMP)
            .query_count(count);
        // SAFETY: valid device and create info.
        let pool =
            unsafe { ctx.device().create_query_pool(&info, None) }.vk("vkCreateQueryPool")?;
        Ok(Self {
            ctx: ctx.clone(),
            pool,
            count,
        })
    }

    /// Resets all queries; record before the first [`Self::cmd_write`].
    ///
    /// # Safety
    /// `cmd` must be recording outside a rendering scope on this device.
    pub unsafe fn cmd_reset(&self, cmd: vk::CommandBuffer) {
        // SAFETY: upheld by the caller.
        unsafe {
            self.ctx
                .device()
                .cmd_reset_query_pool(cmd, self.pool, 0, self.count)
        };
    }

    /// Writes timestamp `index` once all earlier work has passed `stage`.
    ///
    /// # Safety
    /// `cmd` must be recording on this device and `index < count`.
    pub unsafe fn cmd_write(
        &self,
        cmd: vk::CommandBuffer,
        index: u32,
        stage: vk::PipelineStageFlags2,
    ) {
        // SAFETY: upheld by the caller.
        unsafe {
            self.ctx
                .device()
                .cmd_write_timestamp2(cmd, stage, self.pool, index)
        };
    }

    /// Milliseconds between consecutive timestamps among the first `count` (waits for them).
    pub fn read_intervals_ms(&self, count: u32) -> Result<Vec<f64>> {
        let mut ticks = vec![0u64; count.min(self.count) as usize];
        // SAFETY: the queries were written by completed work.
        unsafe {
            self.ctx.device().get_query_pool_results(
                self.pool,
                0,
                &mut ticks,
                vk::QueryResultFlags::TYPE_64 | vk::QueryResultFlags::WAIT,
            )
        }
        .vk("vkGetQueryPoolResults")?;
        let period_ns = f64::from(self.ctx.limits().timestamp_period);
        Ok(ticks
            .windows(2)
            .map(|w| w[1].wrapping_sub(w[0]) as f64 * period_ns * 1e-6)
            .collect())
    }
}

impl Drop for TimestampQueries {
    fn drop(&mut self) {
        // Destroyed once no frame in flight can write it (`retire`).
        self.ctx.retire(vec![Retired::QueryPool(self.pool)]);
    }
}

/// A pipeline-statistics query counting fragment-shader invocations.
pub struct FragmentCounter {
    ctx: Context,
    pool: vk::QueryPool,
}

impl FragmentCounter {
    /// `None` where the device lacks `pipelineStatisticsQuery`.
    pub fn new(ctx: &Context) -> Result<Option<Self>> {
        if !ctx.optional_features().pipeline_statistics_query {
            return Ok(None);
        }
        let info = vk::QueryPoolCreateInfo::default()
            .query_type(vk::QueryType::PIPELINE_STATISTICS)
            .query_count(1)
            .pipeline_statistics(vk::QueryPipelineStatisticFlags::FRAGMENT_SHADER_INVOCATIONS);
        // SAFETY: valid device and create info; the feature is enabled.
        let pool =
            unsafe { ctx.device().create_query_pool(&info, None) }.vk("vkCreateQueryPool")?;
        Ok(Some(Self {
            ctx: ctx.clone(),
            pool,
        }))
    }

    /// Resets the query; record outside a rendering scope before [`Self::cmd_begin`].
    ///
    /// # Safety
    /// `cmd` must be recording outside a rendering scope on this device.
    pub unsafe fn cmd_reset(&self, cmd: vk::CommandBuffer) {
        // SAFETY: upheld by the caller.
        unsafe { self.ctx.device().cmd_reset_query_pool(cmd, self.pool, 0, 1) };
    }

    /// # Safety
    /// `cmd` must be recording on this device, the query reset and not active.
    pub unsafe fn cmd_begin(&self, cmd: vk::CommandBuffer) {
        // SAFETY: upheld by the caller.
        unsafe {
            self.ctx
                .device()
                .cmd_begin_query(cmd, self.pool, 0, vk::QueryControlFlags::empty())
        };
    }

    /// # Safety
    /// `cmd` must be recording on this device with the query active.
    pub unsafe fn cmd_end(&self, cmd: vk::CommandBuffer) {
        // SAFETY: upheld by the caller.
        unsafe { self.ctx.device().cmd_end_query(cmd, self.pool, 0) };
    }

    /// The count (waits for the result).
    pub fn read(&self) -> Result<u64> {
        let mut count = [0u64; 1];
        // SAFETY: the query was ended by completed work.
        unsafe {
            self.ctx.device().get_query_pool_results(
                self.pool,
                0,
                &mut count,
                vk::QueryResultFlags::TYPE_64 | vk::QueryResultFlags::WAIT,
            )
        }
        .vk("vkGetQueryPoolResults")?;
        Ok(count[0])
    }
}

impl Drop for FragmentCounter {
    fn drop(&mut self) {
        // Destroyed once no frame in flight can write it (`retire`).
        self.ctx.retire(vec![Retired::QueryPool(self.pool)]);
    }
}
