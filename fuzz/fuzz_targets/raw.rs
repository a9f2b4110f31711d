//! The raw + JSON reader on arbitrary bytes: the sidecar is the input up to its first NUL byte,
//! the voxels what follows. It must return, never panic or allocate beyond libFuzzer's limit,
//! and any error must be one line naming the file.
#![no_main]

use std::path::Path;

use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let split = data.iter().position(|&b| b == 0).unwrap_or(data.len());
    let (sidecar, voxels) = (&data[..split], data.get(split + 1..).unwrap_or(&[]));
    match dvr::volume::raw::from_parts(sidecar, voxels, Path::new("fuzz.raw")) {
        Ok(loaded) => {
            let v = &loaded.volume;
            let [nx, ny, nz] = v.dims();
            assert_eq!(v.data().len(), nx as usize * ny as usize * nz as usize);
        }
        Err(e) => {
            let message = e.to_string();
            assert!(message.starts_with("fuzz.raw: "), "{message}");
            assert!(!message.contains('\n'), "{message}");
        }
    }
});
