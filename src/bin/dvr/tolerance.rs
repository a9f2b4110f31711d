//! `render.tolerance` on the command line: the library chooses the settings
//! ([`dvr::headless::accuracy::tolerance::apply_tolerance`]); the binary keeps the calibrations in the
//! user's cache directory and says on stderr what was chosen.

use std::path::PathBuf;

use dvr::headless::accuracy::tolerance::{apply_tolerance, ToleranceChoice};
use dvr::scene::Scene;
use dvr::volume::Volume;
use dvr::vulkan::Context;
use dvr::Result;

/// Where `render.tolerance`'s calibrations are cached: `$DVR_CACHE_DIR`, else `dvr/` in the
/// user's cache directory (`$XDG_CACHE_HOME`, `~/.cache`, ...); `None` where there is none.
pub fn calibration_cache_dir() -> Option<PathBuf> {
    match std::env::var_os("DVR_CACHE_DIR") {
        Some(dir) if !dir.is_empty() => Some(PathBuf::from(dir)),
        _ => dirs::cache_dir().map(|dir| dir.join("dvr")),
    }
}

/// Applies the scene's `render.tolerance` (when it has one) with the calibration cache of
/// [`calibration_cache_dir`], saying on stderr what it chose and warning where it falls short.
/// A closed or full stderr drops the lines.
pub fn choose_for_tolerance(
    ctx: Option<&Context>,
    scene: &mut Scene,
    volume: &Volume,
) -> Result<Option<ToleranceChoice>> {
    use std::io::Write as _;
    let cache = calibration_cache_dir();
    let choice = apply_tolerance(ctx, scene, volume, cache.as_deref())?;
    if let Some(choice) = &choice {
        let mut stderr = std::io::stderr().lock();
        let _ = writeln!(stderr, "dvr: {}", choice.summary());
        for warning in choice.warnings() {
            let _ = writeln!(stderr, "dvr: warning: {warning}");
        }
    }
    Ok(choice)
}
