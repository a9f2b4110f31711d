//! Output files written whole or not at all, and never through a link.
//!
//! Every destination is checked before any work (it exists as a regular file, as a symbolic
//! link, or not at all, its directory exists and takes a new file, its name has the format's
//! extension, it is none of the render's inputs and no other output), and its temporary file
//! is made beside it at once, which proves the directory writable. The bytes go to that
//! temporary file, which is flushed to the disk (`sync_all`) and only then renamed over the
//! destination: a failed or interrupted write (a full disk, a file-size limit, a kill) leaves
//! any earlier file at the path as it was, and the temporary file is removed on every error.
//! A destination that is a symbolic link is replaced by the new file, as the rename does; its
//! target is never opened. `-` is standard output.
//!
//! Temporary files are named `.dvr-PID-XXXXXX.part`. Those of this process are listed until
//! they are renamed or removed, so that a signal handler can remove them
//! ([`remove_staged_files`]); those of a process that no longer runs (killed with SIGKILL,
//! or without a handler) are removed when an output is next prepared in their directory.

use std::io::Write as _;
use std::path::{Path, PathBuf};
use std::sync::Mutex;

use tempfile::NamedTempFile;

use crate::error::{Error, Result};
use crate::input::kind_of;

/// The file formats dvr writes.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum FileFormat {
    Png,
    Exr,
    /// A report (`dvr render --report`).
    Json,
    /// A scene file (`dvr view`'s `s`), a calibration cache entry.
    Toml,
    /// A table (`dvr sweep`'s results).
    Csv,
    /// Voxels with a JSON sidecar (`volume::raw::save`).
    Raw,
}

impl FileFormat {
    pub fn name(self) -> &'static str {
        match self {
            Self::Png => "PNG",
            Self::Exr => "EXR",
            Self::Json => "JSON",
            Self::Toml => "TOML",
            Self::Csv => "CSV",
            Self::Raw => "raw",
        }
    }

    /// "a PNG", "an EXR".
    fn with_article(self) -> &'static str {
        match self {
            Self::Png => "a PNG",
            Self::Exr => "an EXR",
            Self::Json => "a JSON",
            Self::Toml => "a TOML",
            Self::Csv => "a CSV",
            Self::Raw => "a raw",
        }
    }

    /// The extension a file of this format must have (any case).
    pub fn extension(self) -> &'static str {
        match self {
            Self::Png => "png",
            Self::Exr => "exr",
            Self::Json => "json",
            Self::Toml => "toml",
            Self::Csv => "csv",
            Self::Raw => "raw",
        }
    }
}

/// Where one output goes.
#[derive(Debug)]
enum Destination {
    Stdout,
    /// The file's final path (a symbolic link itself, never its target), and its temporary
    /// file beside it.
    File {
        path: PathBuf,
        staged: StagedFile,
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
    /// its temporary file. Refused: an existing path that is neither a regular file nor a
    /// symbolic link (a directory, a device, a FIFO), a missing directory or one that takes
    /// no new file, and a name without the format's extension. A link is replaced, never
    /// followed.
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
        // The path itself, not what a link at it points to: the rename replaces a link, so
        // its target is never written (nor its kind or permissions consulted). A replaced
        // regular file keeps its permissions.
        let mut permissions = None;
        match std::fs::symlink_metadata(path) {
            Ok(meta) if meta.is_file() => permissions = Some(meta.permissions()),
            Ok(meta) if meta.file_type().is_symlink() => {}
            Ok(meta) => {
                return Err(refuse(format!(
                    "exists and is {}, not a regular file; refused before rendering",
                    kind_of(&meta)
                )))
            }
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => {}
            Err(e) => return Err(refuse(format!("cannot check the destination: {e}"))),
        }
        let extension = path.extension().and_then(|e| e.to_str());
        if !extension.is_some_and(|e| e.eq_ignore_ascii_case(format.extension())) {
            return Err(refuse(format!(
                "{} file is named .{}; this name would mislabel it (use -o - for standard output)",
                format.with_article(),
                format.extension()
            )));
        }
        let staged = StagedFile::create_in(&directory).map_err(|e| {
            refuse(format!(
                "cannot create a file in {}: {e}",
                directory.display()
            ))
        })?;
        if let Some(permissions) = permissions {
            staged
                .file
                .as_file()
                .set_permissions(permissions)
                .map_err(|e| refuse(format!("cannot keep the file's permissions: {e}")))?;
        }
        Ok(Self {
            requested: path.to_path_buf(),
            format,
            destination: Destination::File {
                path: path.to_path_buf(),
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
            Destination::File { path, .. } => identity_of_name(path),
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
                let file = staged.file.as_file_mut();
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
                staged.persist(&path).map_err(|e| Error::Output {
                    path: requested,
                    message: format!("cannot move the finished file into place: {e}"),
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
        // An input is read through links: its target, and the link's own name, which an
        // output would replace.
        let inputs: Vec<PathBuf> = inputs
            .iter()
            .flat_map(|p| {
                let p = p.as_ref();
                [std::fs::canonicalize(p).ok(), identity_of_name(p)]
            })
            .flatten()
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
            let identity = if stdout { None } else { identity_of_name(path) };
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

/// The directory a path's file is in (`.` for a bare name).
fn directory_of(path: &Path) -> PathBuf {
    match path.parent() {
        Some(parent) if !parent.as_os_str().is_empty() => parent.to_path_buf(),
        _ => PathBuf::from("."),
    }
}

/// `path` with its directory made canonical and its name kept as it is (the file need not
/// exist, and a link at it is not followed): the entry a rename at `path` replaces.
fn identity_of_name(path: &Path) -> Option<PathBuf> {
    let name = path.file_name()?;
    Some(std::fs::canonicalize(directory_of(path)).ok()?.join(name))
}

/// The temporary files of this process that are neither renamed into place nor removed yet.
static STAGED: Mutex<Vec<PathBuf>> = Mutex::new(Vec::new());

/// The listed paths; a panic elsewhere while the list was held leaves it usable.
fn staged_list() -> std::sync::MutexGuard<'static, Vec<PathBuf>> {
    STAGED
        .lock()
        .unwrap_or_else(std::sync::PoisonError::into_inner)
}

/// Removes this process's temporary files that are neither renamed into place nor removed
/// yet: for a handler of SIGINT or SIGTERM (the `dvr` binary's) to call before the process
/// ends, since destructors do not run then. Files already renamed are not touched.
pub fn remove_staged_files() {
    for path in staged_list().drain(..) {
        let _ = std::fs::remove_file(path);
    }
}

/// A temporary file of this process (module notes), listed for [`remove_staged_files`] from
/// its creation until it is renamed into place or dropped (which removes it).
#[derive(Debug)]
pub(crate) struct StagedFile {
    pub(crate) file: NamedTempFile,
    listed: Listed,
}

/// A path in the list of temporary files, taken off it when dropped (empty: already off).
#[derive(Debug)]
struct Listed(PathBuf);

impl Drop for Listed {
    fn drop(&mut self) {
        if !self.0.as_os_str().is_empty() {
            staged_list().retain(|p| *p != self.0);
        }
    }
}

/// The start of every temporary file's name, before the process id.
const STAGED_PREFIX: &str = ".dvr-";
/// The end of every temporary file's name.
const STAGED_SUFFIX: &str = ".part";

impl StagedFile {
    /// Makes a temporary file in `directory` with the mode a file created in place would get
    /// (0666 less the umask), not the temporary file's private 0600, after removing the
    /// temporary files there of processes that no longer run.
    pub(crate) fn create_in(directory: &Path) -> std::io::Result<Self> {
        remove_stale_files(directory);
        let prefix = format!("{STAGED_PREFIX}{}-", std::process::id());
        let mut builder = tempfile::Builder::new();
        builder.prefix(&prefix).suffix(STAGED_SUFFIX);
        #[cfg(unix)]
        {
            use std::os::unix::fs::PermissionsExt as _;
            builder.permissions(std::fs::Permissions::from_mode(0o666));
        }
        // Listed while the list is held, so a handler never misses a file that exists.
        let mut list = staged_list();
        let file = builder.tempfile_in(directory)?;
        list.push(file.path().to_path_buf());
        let listed = Listed(file.path().to_path_buf());
        Ok(Self { file, listed })
    }

    /// Renames the file to `path` (replacing what is there, a link included).
    pub(crate) fn persist(self, path: &Path) -> std::io::Result<()> {
        let Self { file, mut listed } = self;
        // Renamed while the list is held, so a handler removes it before or not at all.
        let mut list = staged_list();
        let persisted = file.persist(path).map(drop).map_err(|e| e.error);
        list.retain(|p| *p != listed.0);
        listed.0 = PathBuf::new();
        persisted
    }
}

/// Removes the temporary files (module notes) in `directory` whose process no longer runs:
/// left by a process killed without a chance to clean up. Another live process's files, and
/// this one's, are kept. Where processes cannot be looked up (no `/proc`), nothing is removed.
/// A process of another PID namespace (another container writing into a shared directory)
/// looks gone from here: that is the one case where a live run's file could be removed.
fn remove_stale_files(directory: &Path) {
    let proc = Path::new("/proc");
    if !proc.join("self").exists() {
        return;
    }
    let Ok(entries) = std::fs::read_dir(directory) else {
        return;
    };
    let own = std::process::id();
    for entry in entries.flatten() {
        let name = entry.file_name();
        let Some(pid) = name
            .to_str()
            .and_then(|n| n.strip_prefix(STAGED_PREFIX))
            .filter(|n| n.ends_with(STAGED_SUFFIX))
            .and_then(|n| n.split_once('-'))
            .and_then(|(pid, _)| pid.parse::<u32>().ok())
        else {
            continue;
        };
        let is_file = entry.file_type().is_ok_and(|t| t.is_file());
        if pid != own && is_file && !proc.join(pid.to_string()).exists() {
            let _ = std::fs::remove_file(entry.path());
        }
    }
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
    fn a_link_is_replaced_and_its_target_never_written() {
        let dir = scratch("links");
        let sentinel = dir.join("sentinel.png");
        std::fs::write(&sentinel, b"sentinel").expect("sentinel");
        let cases = [
            ("to-file.png", sentinel.clone()),
            ("to-device.png", PathBuf::from("/dev/full")),
            ("dangling.png", dir.join("missing.png")),
        ];
        for (name, target) in cases {
            let link = dir.join(name);
            std::os::unix::fs::symlink(&target, &link).expect("link");
            write_file(&link, FileFormat::Png, b"new".to_vec()).expect("written");
            let meta = std::fs::symlink_metadata(&link).expect("meta");
            assert!(meta.is_file(), "{name}: the link itself became the file");
            assert_eq!(std::fs::read(&link).expect("read"), b"new");
        }
        assert_eq!(std::fs::read(&sentinel).expect("sentinel"), b"sentinel");
        assert!(!dir.join("missing.png").exists());
        // A link to an input is no input itself: replacing it leaves the input as it was.
        let input = dir.join("input.png");
        std::fs::write(&input, b"input").expect("input");
        let to_input = dir.join("to-input.png");
        std::os::unix::fs::symlink(&input, &to_input).expect("link");
        Outputs::prepare(&[(&to_input, FileFormat::Png)], &[&input])
            .expect("prepared")
            .commit(&[b"out".to_vec()])
            .expect("written");
        assert_eq!(std::fs::read(&input).expect("input"), b"input");
        // An output at the name of an input that is a link would replace the input's name.
        let error =
            Outputs::prepare(&[(&to_input, FileFormat::Png)], &[&to_input]).expect_err("refused");
        assert!(error.to_string().contains("is an input"), "{error}");
        assert!(leftovers(&dir).is_empty(), "{:?}", leftovers(&dir));
    }

    #[test]
    fn temporary_files_are_listed_until_renamed_or_dropped() {
        let dir = scratch("listed");
        let listed = |path: &Path| staged_list().iter().any(|p| p == path);
        let staged = StagedFile::create_in(&dir).expect("staged");
        let path = staged.file.path().to_path_buf();
        let name = path.file_name().and_then(|n| n.to_str()).expect("name");
        assert!(
            name.starts_with(&format!(".dvr-{}-", std::process::id())),
            "{name}"
        );
        assert!(listed(&path));
        drop(staged);
        assert!(!listed(&path) && !path.exists());
        let staged = StagedFile::create_in(&dir).expect("staged");
        let path = staged.file.path().to_path_buf();
        staged.persist(&dir.join("kept.png")).expect("renamed");
        assert!(!listed(&path));
        assert!(dir.join("kept.png").exists());
    }

    #[cfg(target_os = "linux")]
    #[test]
    fn stale_temporary_files_of_dead_processes_are_swept_and_live_ones_kept() {
        let dir = scratch("stale");
        // Process ids above the kernel's pid_max (at most 2^22) never run.
        let dead = dir.join(".dvr-4194305-abcdef.part");
        let live = dir.join(format!(".dvr-{}-abcdef.part", std::process::id()));
        let parent = dir.join(".dvr-1-abcdef.part");
        let other = dir.join(".dvr-4194305-abcdef.png");
        for path in [&dead, &live, &parent, &other] {
            std::fs::write(path, b"").expect("file");
        }
        write_file(&dir.join("a.png"), FileFormat::Png, b"a".to_vec()).expect("written");
        assert!(!dead.exists(), "a dead process's temporary file is swept");
        assert!(live.exists() && parent.exists() && other.exists());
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
