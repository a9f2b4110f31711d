//! Output files written whole or not at all.
//!
//! Every destination is checked before any work (it exists as a regular file or not at all,
//! its directory exists and takes a new file, its name has the format's extension, it is
//! none of the render's inputs and no other output), and its temporary file is made beside
//! it at once, which proves the directory writable. The bytes go to that temporary file,
//! which is flushed to the disk (`sync_all`) and only then renamed over the destination: a
//! failed or interrupted write (a full disk, a file-size limit, a kill) leaves any earlier
//! file at the path as it was, and the temporary file is removed on every error. `-` is
//! standard output.

use std::io::Write as _;
use std::path::{Path, PathBuf};

use tempfile::NamedTempFile;

use crate::error::{Error, Result};

/// The file formats dvr writes.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum FileFormat {
    Png,
    Exr,
    /// A report (`dvr render --report`).
    Json,
    /// A scene file (`dvr view`'s `s`).
    Toml,
}

impl FileFormat {
    pub fn name(self) -> &'static str {
        match self {
            Self::Png => "PNG",
            Self::Exr => "EXR",
            Self::Json => "JSON",
            Self::Toml => "TOML",
        }
    }

    /// "a PNG", "an EXR".
    fn with_article(self) -> &'static str {
        match self {
            Self::Png => "a PNG",
            Self::Exr => "an EXR",
            Self::Json => "a JSON",
            Self::Toml => "a TOML",
        }
    }

    /// The extension a file of this format must have (any case).
    pub fn extension(self) -> &'static str {
        match self {
            Self::Png => "png",
            Self::Exr => "exr",
            Self::Json => "json",
            Self::Toml => "toml",
        }
    }
}

/// Where one output goes.
#[derive(Debug)]
enum Destination {
    Stdout,
    /// The file's final path (a symbolic link's target), and its temporary file beside it.
    File {
        path: PathBuf,
        staged: NamedTempFile,
    },
}

/// One output, checked, with its temporary file made.
#[derive(Debug)]
pub struct OutputFile {
    /// The path as given, for messages.
    requested: PathBuf,
    format: FileFormat,
    destination: Destination,
}

impl OutputFile {
    /// Checks `path` as the destination of a `format` file (`-`: standard output) and makes
    /// its temporary file. Refused: an existing path that is not a regular file (a
    /// directory, a device, a FIFO), a missing directory or one that takes no new file, and
    /// a name without the format's extension.
    pub fn prepare(path: &Path, format: FileFormat) -> Result<Self> {
        let refuse = |message: String| Error::Output {
            path: path.to_path_buf(),
            message,
        };
        if path == Path::new("-") {
            return Ok(Self {
                requested: path.to_path_buf(),
                format,
                destination: Destination::Stdout,
            });
        }
        let directory_of = |p: &Path| match p.parent() {
            Some(parent) if !parent.as_os_str().is_empty() => parent.to_path_buf(),
            _ => PathBuf::from("."),
        };
        let directory = directory_of(path);
        match std::fs::metadata(&directory) {
            Ok(meta) if meta.is_dir() => {}
            Ok(_) => {
                return Err(refuse(format!(
                    "{} is not a directory",
                    directory.display()
                )))
            }
            Err(e) => {
                return Err(refuse(format!(
                    "its directory {} cannot be used: {e}",
                    directory.display()
                )))
            }
        }
        // Writing through a symbolic link replaces its target, as writing in place would; a
        // replaced file keeps its permissions.
        let mut permissions = None;
        let target = match std::fs::metadata(path) {
            Ok(meta) if meta.is_file() => {
                permissions = Some(meta.permissions());
                std::fs::canonicalize(path)
                    .map_err(|e| refuse(format!("cannot resolve the path: {e}")))?
            }
            Ok(meta) => {
                return Err(refuse(format!(
                    "exists and is {}, not a regular file; refused before rendering",
                    kind_of(&meta)
                )))
            }
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => path.to_path_buf(),
            Err(e) => return Err(refuse(format!("cannot check the destination: {e}"))),
        };
        let extension = path.extension().and_then(|e| e.to_str());
        if !extension.is_some_and(|e| e.eq_ignore_ascii_case(format.extension())) {
            return Err(refuse(format!(
                "{} file is named .{}; this name would mislabel it (use -o - for standard output)",
                format.with_article(),
                format.extension()
            )));
        }
        let directory = directory_of(&target);
        let mut builder = tempfile::Builder::new();
        builder.prefix(".dvr-").suffix(".part");
        // A new file gets the mode a file created in place would (0666 less the umask), not
        // the temporary file's private 0600.
        #[cfg(unix)]
        {
            use std::os::unix::fs::PermissionsExt as _;
            builder.permissions(std::fs::Permissions::from_mode(0o666));
        }
        let staged = builder.tempfile_in(&directory).map_err(|e| {
            refuse(format!(
                "cannot create a file in {}: {e}",
                directory.display()
            ))
        })?;
        if let Some(permissions) = permissions {
            staged
                .as_file()
                .set_permissions(permissions)
                .map_err(|e| refuse(format!("cannot keep the file's permissions: {e}")))?;
        }
        Ok(Self {
            requested: path.to_path_buf(),
            format,
            destination: Destination::File {
                path: target,
                staged,
            },
        })
    }

    /// The path as given (`-` for standard output).
    pub fn path(&self) -> &Path {
        &self.requested
    }

    pub fn format(&self) -> FileFormat {
        self.format
    }

    pub fn is_stdout(&self) -> bool {
        matches!(self.destination, Destination::Stdout)
    }

    /// The path, or "standard output", for people.
    pub fn describe(&self) -> String {
        match self.destination {
            Destination::Stdout => "standard output".to_owned(),
            Destination::File { .. } => self.requested.display().to_string(),
        }
    }

    /// The file as one path for comparisons: the canonical directory and the name.
    fn identity(&self) -> Option<PathBuf> {
        match &self.destination {
            Destination::Stdout => None,
            Destination::File { path, .. } => canonical_identity(path),
        }
    }

    /// Writes `bytes` to the temporary file and flushes it to the disk (standard output:
    /// writes them; a closed pipe ends quietly).
    fn stage(&mut self, bytes: &[u8]) -> Result<()> {
        match &mut self.destination {
            Destination::Stdout => {
                let mut stdout = std::io::stdout().lock();
                match stdout.write_all(bytes).and_then(|()| stdout.flush()) {
                    Err(e) if e.kind() != std::io::ErrorKind::BrokenPipe => Err(Error::Output {
                        path: self.requested.clone(),
                        message: format!("cannot write to standard output: {e}"),
                    }),
                    _ => Ok(()),
                }
            }
            Destination::File { staged, .. } => {
                let file = staged.as_file_mut();
                let written = file
                    .write_all(bytes)
                    .and_then(|()| file.flush())
                    .and_then(|()| file.sync_all());
                written.map_err(|e| Error::Output {
                    path: self.requested.clone(),
                    message: format!("cannot write the {} file: {e}", self.format.name()),
                })
            }
        }
    }

    /// Renames the staged file over the destination.
    fn commit(self) -> Result<()> {
        let requested = self.requested;
        match self.destination {
            Destination::Stdout => Ok(()),
            Destination::File { path, staged } => {
                staged.persist(&path).map(drop).map_err(|e| Error::Output {
                    path: requested,
                    message: format!("cannot move the finished file into place: {}", e.error),
                })
            }
        }
    }
}

/// The outputs of one command, checked together before any work.
#[derive(Debug)]
pub struct Outputs {
    files: Vec<OutputFile>,
}

impl Outputs {
    /// Checks every `(path, format)` as [`OutputFile::prepare`] does, and that none is one of
    /// `inputs` (the scene file, the volume's files) or another output, and that at most one
    /// is standard output.
    pub fn prepare(requests: &[(&Path, FileFormat)], inputs: &[impl AsRef<Path>]) -> Result<Self> {
        let mut files: Vec<OutputFile> = Vec::with_capacity(requests.len());
        let inputs: Vec<PathBuf> = inputs
            .iter()
            .filter_map(|p| canonical_identity(p.as_ref()))
            .collect();
        for &(path, format) in requests {
            let refuse = |message: String| Error::Output {
                path: path.to_path_buf(),
                message,
            };
            let stdout = path == Path::new("-");
            if stdout && files.iter().any(OutputFile::is_stdout) {
                return Err(refuse("only one output can go to standard output".into()));
            }
            let identity = if stdout {
                None
            } else {
                canonical_identity(path)
            };
            if let Some(identity) = &identity {
                if inputs.contains(identity) {
                    return Err(refuse(
                        "is an input of this command; refused to overwrite it".into(),
                    ));
                }
                if let Some(other) = files
                    .iter()
                    .find(|f| f.identity().as_ref() == Some(identity))
                {
                    return Err(refuse(format!(
                        "is also the {} output; give the two outputs different paths",
                        other.format.name()
                    )));
                }
            }
            let file = OutputFile::prepare(path, format)?;
            files.push(file);
        }
        Ok(Self { files })
    }

    /// The outputs, in the order they were requested.
    pub fn files(&self) -> &[OutputFile] {
        &self.files
    }

    /// Writes `contents[i]` to output `i`: every file is written and flushed to the disk
    /// first, then each is renamed into place. On an error the temporary files are removed
    /// and the destinations keep what they held.
    pub fn commit(mut self, contents: &[Vec<u8>]) -> Result<()> {
        if contents.len() != self.files.len() {
            return Err(Error::invalid(format!(
                "{} outputs but {} contents",
                self.files.len(),
                contents.len()
            )));
        }
        for (file, bytes) in self.files.iter_mut().zip(contents) {
            file.stage(bytes)?;
        }
        self.files.into_iter().try_for_each(OutputFile::commit)
    }
}

/// Writes `bytes` to `path` whole or not at all (see the module's notes).
pub fn write_file(path: &Path, format: FileFormat, bytes: Vec<u8>) -> Result<()> {
    Outputs::prepare(&[(path, format)], &[] as &[&Path])?.commit(&[bytes])
}

/// `path` with its directory made canonical (the file itself need not exist).
fn canonical_identity(path: &Path) -> Option<PathBuf> {
    if let Ok(full) = std::fs::canonicalize(path) {
        return Some(full);
    }
    let name = path.file_name()?;
    let directory = match path.parent() {
        Some(p) if !p.as_os_str().is_empty() => p,
        _ => Path::new("."),
    };
    Some(std::fs::canonicalize(directory).ok()?.join(name))
}

/// What a non-regular file is, for messages.
fn kind_of(meta: &std::fs::Metadata) -> &'static str {
    let kind = meta.file_type();
    if kind.is_dir() {
        return "a directory";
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

    fn scratch(name: &str) -> PathBuf {
        let dir = std::env::temp_dir().join(format!("dvr-output-{name}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).expect("scratch");
        dir
    }

    fn leftovers(dir: &Path) -> Vec<String> {
        std::fs::read_dir(dir)
            .expect("dir")
            .filter_map(|e| e.ok()?.file_name().into_string().ok())
            .filter(|n| n.ends_with(".part"))
            .collect()
    }

    #[test]
    fn a_written_file_replaces_the_old_one_and_leaves_no_temporary_file() {
        let dir = scratch("replace");
        let path = dir.join("a.png");
        std::fs::write(&path, b"old").expect("old");
        write_file(&path, FileFormat::Png, b"new".to_vec()).expect("written");
        assert_eq!(std::fs::read(&path).expect("read"), b"new");
        assert!(leftovers(&dir).is_empty(), "{:?}", leftovers(&dir));
    }

    #[test]
    fn refusals_come_before_any_byte_and_keep_the_old_file() {
        let dir = scratch("refusals");
        let scene = dir.join("scene.png");
        std::fs::write(&scene, b"input").expect("input");
        let cases: [(&[(&Path, FileFormat)], &str); 5] = [
            (&[(&dir.join("x.jpg"), FileFormat::Png)], "is named .png"),
            (&[(&dir.join("noext"), FileFormat::Exr)], "is named .exr"),
            (&[(&dir, FileFormat::Png)], "is a directory"),
            (&[(&scene, FileFormat::Png)], "is an input"),
            (
                &[
                    (&dir.join("b.png"), FileFormat::Png),
                    (&dir.join("./b.png"), FileFormat::Png),
                ],
                "is also the PNG output",
            ),
        ];
        for (requests, expected) in cases {
            let error = Outputs::prepare(requests, &[&scene]).expect_err("refused");
            assert!(
                error.to_string().contains(expected),
                "{error} (expected {expected})"
            );
        }
        let missing = dir.join("missing").join("a.png");
        let error = OutputFile::prepare(&missing, FileFormat::Png).expect_err("refused");
        assert!(error.to_string().contains("cannot be used"), "{error}");
        let under_a_file = scene.join("a.png");
        let error = OutputFile::prepare(&under_a_file, FileFormat::Png).expect_err("refused");
        assert!(error.to_string().contains("not a directory"), "{error}");
        let folder = dir.join("folder.png");
        std::fs::create_dir(&folder).expect("folder");
        let error = OutputFile::prepare(&folder, FileFormat::Png).expect_err("refused");
        assert!(error.to_string().contains("is a directory"), "{error}");
        assert_eq!(std::fs::read(&scene).expect("input"), b"input");
        assert!(leftovers(&dir).is_empty(), "{:?}", leftovers(&dir));
    }

    #[cfg(unix)]
    #[test]
    fn a_device_behind_a_link_is_refused() {
        let dir = scratch("device");
        let device = dir.join("full.png");
        std::os::unix::fs::symlink("/dev/full", &device).expect("link");
        let error = OutputFile::prepare(&device, FileFormat::Png).expect_err("refused");
        assert!(error.to_string().contains("a device"), "{error}");
        assert!(leftovers(&dir).is_empty());
    }

    #[cfg(unix)]
    #[test]
    fn a_new_file_gets_the_umasks_mode_and_a_replaced_one_keeps_its_own() {
        use std::os::unix::fs::PermissionsExt as _;
        let dir = scratch("modes");
        let mode = |p: &Path| std::fs::metadata(p).expect("meta").permissions().mode() & 0o777;
        let fresh = dir.join("fresh.png");
        write_file(&fresh, FileFormat::Png, b"a".to_vec()).expect("written");
        let plain = dir.join("plain");
        std::fs::write(&plain, b"a").expect("plain");
        assert_eq!(mode(&fresh), mode(&plain), "as a file created in place");
        let kept = dir.join("kept.png");
        std::fs::write(&kept, b"a").expect("kept");
        std::fs::set_permissions(&kept, std::fs::Permissions::from_mode(0o640)).expect("chmod");
        write_file(&kept, FileFormat::Png, b"b".to_vec()).expect("written");
        assert_eq!(mode(&kept), 0o640);
    }
}
