//! Compiles every GLSL stage under `shaders/` to SPIR-V with shaderc (glslang) and embeds the
//! result in the library, so nothing is read from disk at run time.
//!
//! - A stage is a file ending in `.vert`, `.frag` or `.comp`; `.glsl` files are include-only.
//! - `#include "x.glsl"` resolves relative to the including file, then to `shaders/`.
//! - A stage may declare variants, one per line: `//! variant NAME DEFINE[=VALUE] ...`. Each
//!   variant is compiled with those macros and embedded as `path#NAME`; a stage without
//!   variants is embedded once as `path`.
//! - Release builds optimise for performance; debug builds keep debug info.
//! - A compile error fails the build with glslang's `file:line: message`.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

const STAGE_EXTENSIONS: [(&str, shaderc::ShaderKind); 3] = [
    ("vert", shaderc::ShaderKind::Vertex),
    ("frag", shaderc::ShaderKind::Fragment),
    ("comp", shaderc::ShaderKind::Compute),
];

struct Variant {
    name: Option<String>,
    defines: Vec<(String, Option<String>)>,
}

fn main() {
    if let Err(message) = run() {
        eprintln!("{message}");
        std::process::exit(1);
    }
}

fn run() -> Result<(), String> {
    let root = PathBuf::from(std::env::var("CARGO_MANIFEST_DIR").map_err(|e| e.to_string())?)
        .join("shaders");
    let out_dir = PathBuf::from(std::env::var("OUT_DIR").map_err(|e| e.to_string())?);
    let release = std::env::var("PROFILE").is_ok_and(|p| p == "release");
    println!("cargo:rerun-if-changed={}", root.display());

    let mut files = Vec::new();
    collect_files(&root, &mut files)?;
    files.sort();

    let compiler =
        shaderc::Compiler::new().map_err(|e| format!("shaderc: cannot create a compiler: {e}"))?;
    let mut table = String::from("pub static SPIRV: &[(&str, &[u8])] = &[\n");
    for file in &files {
        println!("cargo:rerun-if-changed={}", file.display());
        let Some(kind) = stage_kind(file) else {
            continue;
        };
        let relative = file
            .strip_prefix(&root)
            .map_err(|e| e.to_string())?
            .to_string_lossy()
            .replace('\\', "/");
        let source = std::fs::read_to_string(file)
            .map_err(|e| format!("{}: cannot read: {e}", file.display()))?;
        for variant in parse_variants(&source) {
            let key = match &variant.name {
                Some(name) => format!("{relative}#{name}"),
                None => relative.clone(),
            };
            let spirv = compile(&compiler, &root, file, &source, kind, &variant, release)?;
            let spv_path = out_dir.join(format!("{}.spv", key.replace(['/', '#'], "_")));
            std::fs::write(&spv_path, spirv)
                .map_err(|e| format!("{}: cannot write: {e}", spv_path.display()))?;
            writeln!(
                table,
                "    ({key:?}, include_bytes!({:?})),",
                spv_path.display()
            )
            .map_err(|e| e.to_string())?;
        }
    }
    table.push_str("];\n");
    std::fs::write(out_dir.join("shaders.rs"), table).map_err(|e| e.to_string())
}

fn collect_files(dir: &Path, files: &mut Vec<PathBuf>) -> Result<(), String> {
    let entries = std::fs::read_dir(dir).map_err(|e| format!("{}: {e}", dir.display()))?;
    for entry in entries {
        let path = entry.map_err(|e| e.to_string())?.path();
        if path.is_dir() {
            collect_files(&path, files)?;
        } else {
            files.push(path);
        }
    }
    Ok(())
}

fn stage_kind(path: &Path) -> Option<shaderc::ShaderKind> {
    let extension = path.extension()?.to_str()?;
    STAGE_EXTENSIONS
        .iter()
        .find(|(ext, _)| *ext == extension)
        .map(|(_, kind)| *kind)
}

fn parse_variants(source: &str) -> Vec<Variant> {
    let variants: Vec<Variant> = source
        .lines()
        .filter_map(|line| line.trim().strip_prefix("//! variant "))
        .filter_map(|spec| {
            let mut words = spec.split_whitespace();
            let name = words.next()?.to_string();
            let defines = words
                .map(|word| match word.split_once('=') {
                    Some((k, v)) => (k.to_string(), Some(v.to_string())),
                    None => (word.to_string(), None),
                })
                .collect();
            Some(Variant {
                name: Some(name),
                defines,
            })
        })
        .collect();
    if variants.is_empty() {
        vec![Variant {
            name: None,
            defines: Vec::new(),
        }]
    } else {
        variants
    }
}

fn compile(
    compiler: &shaderc::Compiler,
    root: &Path,
    file: &Path,
    source: &str,
    kind: shaderc::ShaderKind,
    variant: &Variant,
    release: bool,
) -> Result<Vec<u8>, String> {
    let mut options = shaderc::CompileOptions::new()
        .map_err(|e| format!("shaderc: cannot create compile options: {e}"))?;
    // Vulkan1_4 silently yields SPIR-V 1.0 with Debian's shaderc 2023.2 (TOOLCHAIN.md).
    options.set_target_env(
        shaderc::TargetEnv::Vulkan,
        shaderc::EnvVersion::Vulkan1_3 as u32,
    );
    options.set_source_language(shaderc::SourceLanguage::GLSL);
    if release {
        options.set_optimization_level(shaderc::OptimizationLevel::Performance);
    } else {
        options.set_generate_debug_info();
    }
    for (name, value) in &variant.defines {
        options.add_macro_definition(name, value.as_deref());
    }
    let root = root.to_path_buf();
    options.set_include_callback(move |requested, _kind, requester, _depth| {
        let requester_dir = Path::new(requester)
            .parent()
            .map(Path::to_path_buf)
            .unwrap_or_else(|| root.clone());
        let candidates = [requester_dir.join(requested), root.join(requested)];
        let found = candidates
            .iter()
            .find(|p| p.is_file())
            .ok_or_else(|| format!("cannot find include {requested:?} from {requester}"))?;
        println!("cargo:rerun-if-changed={}", found.display());
        let content = std::fs::read_to_string(found)
            .map_err(|e| format!("{}: cannot read: {e}", found.display()))?;
        Ok(shaderc::ResolvedInclude {
            resolved_name: found.to_string_lossy().into_owned(),
            content,
        })
    });
    let name = file.to_string_lossy();
    compiler
        .compile_into_spirv(source, kind, &name, "main", Some(&options))
        .map(|artifact| artifact.as_binary_u8().to_vec())
        .map_err(|error| format!("shader compilation failed:\n{error}"))
}
