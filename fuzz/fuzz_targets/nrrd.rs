//! The NRRD reader on arbitrary bytes (attached data, raw or gzip): it must return, never
//! panic, hang or allocate beyond libFuzzer's limit, and any error must be one line naming the
//! file.
#![no_main]

use std::path::Path;

use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    match dvr::volume::nrrd::from_bytes(data, Path::new("fuzz.nrrd")) {
        Ok(loaded) => {
            let v = &loaded.volume;
            let [nx, ny, nz] = v.dims();
            assert_eq!(v.data().len(), nx as usize * ny as usize * nz as usize);
            assert!(v.window()[0].is_finite() && v.window()[1].is_finite());
        }
        Err(e) => {
            let message = e.to_string();
            assert!(message.starts_with("fuzz.nrrd: "), "{message}");
            assert!(!message.contains('\n'), "{message}");
        }
    }
});
