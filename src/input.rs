//! Input files opened without blocking: a path that names a FIFO, a device or a socket is
//! refused in one line, never opened for a read that could wait forever or never end.
//!
//! The file is opened first, with `O_NONBLOCK` (opening a FIFO would otherwise wait for a
//! writer), and its kind is taken from the open file (`fstat`), so that what is checked is
//! what is read, even if the path changes in between. `O_NONBLOCK` has no effect on reading
//! a regular file.

use std::fs::File;
use std::path::Path;

/// Opens `path` for reading, which must be a regular file; returns it and its length, or why
/// it cannot be read (for the caller's message, which names the file).
pub fn open_regular(path: &Path) -> std::result::Result<(File, u64), String> {
    let mut options = std::fs::OpenOptions::new();
    options.read(true);
    #[cfg(unix)]
    {
        use std::os::unix::fs::OpenOptionsExt as _;
        options.custom_flags(libc::O_NONBLOCK);
    }
    let file = options.open(path).map_err(|e| e.to_string())?;
    let meta = file.metadata().map_err(|e| e.to_string())?;
    if !meta.is_file() {
        return Err(format!("it is {}, not a regular file", kind_of(&meta)));
    }
    Ok((file, meta.len()))
}

/// What a file that is not a regular file is, for messages.
pub fn kind_of(meta: &std::fs::Metadata) -> &'static str {
    let kind = meta.file_type();
    if kind.is_dir() {
        return "a directory";
    }
    if kind.is_symlink() {
        return "a symbolic link";
    }
    #[cfg(unix)]
    {
        use std::os::unix::fs::FileTypeExt as _;
        if kind.is_fifo() {
            return "a FIFO";
        }
        if kind.is_char_device() || kind.is_block_device() {
            return "a device";
        }
        if kind.is_socket() {
            return "a socket";
        }
    }
    "not a file"
}

#[cfg(test)]
mod tests {
    use super::*;

    #[cfg(unix)]
    #[test]
    fn fifos_devices_and_directories_are_refused_without_blocking() {
        let dir = std::env::temp_dir().join(format!("dvr-input-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).expect("dir");
        let fifo = dir.join("f.png");
        let made = std::process::Command::new("mkfifo").arg(&fifo).status();
        assert!(made.is_ok_and(|s| s.success()), "mkfifo");
        let cases = [
            (fifo.as_path(), "a FIFO"),
            (Path::new("/dev/null"), "a device"),
            (dir.as_path(), "a directory"),
        ];
        for (path, kind) in cases {
            let why = open_regular(path).expect_err("refused");
            assert!(why.contains(kind), "{why}");
        }
        let file = dir.join("a.txt");
        std::fs::write(&file, b"abc").expect("file");
        let (_, len) = open_regular(&file).expect("opened");
        assert_eq!(len, 3);
    }
}
