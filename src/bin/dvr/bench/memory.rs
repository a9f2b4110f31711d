//! What frames leave behind: the process's resident memory and the allocator's usage, sampled
//! after the first measured frame and after the last. Every resource a frame creates is reused
//! or released, so both stay flat however many frames run (tests/resources.rs holds the
//! renderers to that); `dvr bench` reports the trend so a user sees it on their own driver.

use serde::Serialize;

use dvr::vulkan::Context;

/// Memory in use at one moment.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize)]
pub struct MemoryUse {
    /// The process's resident set (`VmRSS`), KiB; `None` where `/proc/self/status` is absent.
    pub resident_kib: Option<u64>,
    /// Bytes the context's allocator has handed out.
    pub allocated_bytes: u64,
    /// Live allocations, and the device-memory blocks they come from.
    pub allocations: usize,
    pub blocks: usize,
}

impl MemoryUse {
    /// The process and `ctx`'s allocator now.
    pub fn now(ctx: &Context) -> Self {
        let report = ctx.allocator().lock().map(|a| a.generate_report()).ok();
        Self {
            resident_kib: process_status_kib("VmRSS"),
            allocated_bytes: report.as_ref().map_or(0, |r| r.total_allocated_bytes),
            allocations: report.as_ref().map_or(0, |r| r.allocations.len()),
            blocks: report.as_ref().map_or(0, |r| r.blocks.len()),
        }
    }
}

/// Memory after the first measured frame and after the last, and the process's peak.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize)]
pub struct MemoryTrend {
    pub first: MemoryUse,
    pub last: MemoryUse,
    /// The process's peak resident set so far (`VmHWM`), KiB.
    pub peak_resident_kib: Option<u64>,
}

impl MemoryTrend {
    /// One line for people.
    pub fn summary_text(&self) -> String {
        let kib = |v: Option<u64>| v.map_or_else(|| "n/a".to_owned(), |v| format!("{v} KiB"));
        format!(
            "resident {} -> {} (peak {}), allocator {} -> {} B in {} -> {} allocations",
            kib(self.first.resident_kib),
            kib(self.last.resident_kib),
            kib(self.peak_resident_kib),
            self.first.allocated_bytes,
            self.last.allocated_bytes,
            self.first.allocations,
            self.last.allocations,
        )
    }
}

/// A `kB` field of `/proc/self/status` (Linux).
pub fn process_status_kib(field: &str) -> Option<u64> {
    let status = std::fs::read_to_string("/proc/self/status").ok()?;
    status.lines().find_map(|line| {
        let value = line.strip_prefix(field)?.strip_prefix(':')?;
        value.trim().strip_suffix("kB")?.trim().parse().ok()
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_process_status_has_its_resident_and_peak_sets_on_linux() {
        if cfg!(target_os = "linux") {
            let rss = process_status_kib("VmRSS").expect("VmRSS");
            let peak = process_status_kib("VmHWM").expect("VmHWM");
            assert!(rss > 0 && peak >= rss, "VmRSS {rss} KiB, VmHWM {peak} KiB");
        }
        assert_eq!(process_status_kib("NoSuchField"), None);
    }
}
