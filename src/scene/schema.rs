//! Stage one of parsing: what serde reads (every key optional, so that stage two can say which
//! is missing), and toml's errors as one line.

use serde::Deserialize;

#[derive(Deserialize)]
pub(super) struct RawScene {
    pub(super) volume: Option<RawVolume>,
    pub(super) transfer: Option<RawTransfer>,
    pub(super) camera: Option<RawCamera>,
    pub(super) render: Option<RawRender>,
    pub(super) shading: Option<RawShading>,
    pub(super) shadow: Option<RawShadow>,
    pub(super) opaque: Option<Vec<RawOpaque>>,
}

#[derive(Deserialize)]
pub(super) struct RawOpaque {
    pub(super) corners: Option<Vec<Vec<f64>>>,
    pub(super) color: Option<Vec<f64>>,
}

#[derive(Deserialize)]
pub(super) struct RawVolume {
    pub(super) path: Option<String>,
    pub(super) synthetic: Option<String>,
    pub(super) size: Option<Vec<i64>>,
    pub(super) window: Option<Vec<f64>>,
    pub(super) bricks: Option<RawBricks>,
    pub(super) brick_size: Option<i64>,
}

/// `render.lod`: `"auto"`, or a level.
#[derive(Deserialize)]
#[serde(untagged)]
pub(super) enum RawLod {
    Level(i64),
    Word(String),
}

/// `volume.bricks`: `"auto"`, or a boolean.
#[derive(Deserialize)]
#[serde(untagged)]
pub(super) enum RawBricks {
    Flag(bool),
    Word(String),
}

#[derive(Deserialize)]
pub(super) struct RawTransfer {
    pub(super) points: Option<Vec<Vec<f64>>>,
    pub(super) opacity_unit: Option<f64>,
    pub(super) classification: Option<String>,
    pub(super) classified_format: Option<String>,
}

#[derive(Deserialize, Default)]
pub(super) struct RawCamera {
    pub(super) eye: Option<Vec<f64>>,
    pub(super) target: Option<Vec<f64>>,
    pub(super) up: Option<Vec<f64>>,
    pub(super) projection: Option<String>,
    pub(super) fov_y: Option<f64>,
    pub(super) ortho_height: Option<f64>,
    pub(super) width: Option<i64>,
    pub(super) height: Option<i64>,
}

#[derive(Deserialize)]
pub(super) struct RawRender {
    pub(super) method: Option<String>,
    pub(super) compositing: Option<String>,
    pub(super) step: Option<f64>,
    pub(super) slices: Option<i64>,
    pub(super) background: Option<Vec<f64>>,
    pub(super) framebuffer: Option<String>,
    pub(super) early_termination: Option<f64>,
    pub(super) empty_space_skipping: Option<bool>,
    pub(super) lod: Option<RawLod>,
    pub(super) lod_scale: Option<f64>,
    pub(super) jitter: Option<bool>,
    pub(super) jitter_seed: Option<i64>,
    pub(super) slice2d_correction: Option<bool>,
    pub(super) tolerance: Option<f64>,
}

#[derive(Deserialize)]
pub(super) struct RawShading {
    pub(super) ambient: Option<f64>,
    pub(super) diffuse: Option<f64>,
    pub(super) specular: Option<f64>,
    pub(super) shininess: Option<f64>,
    pub(super) gradients: Option<String>,
    pub(super) light_dir: Option<Vec<f64>>,
}

#[derive(Deserialize)]
pub(super) struct RawShadow {
    pub(super) light_dir: Option<Vec<f64>>,
    pub(super) light_color: Option<Vec<f64>>,
    pub(super) light_resolution: Option<Vec<i64>>,
    pub(super) ambient: Option<f64>,
}

/// `render.foo`, `transfer.points[3]`: the dotted key path of an ignored value.
pub(super) fn key_path(path: &serde_ignored::Path) -> String {
    fn walk(path: &serde_ignored::Path, out: &mut String) {
        use serde_ignored::Path as P;
        match path {
            P::Root => {}
            P::Seq { parent, index } => {
                walk(parent, out);
                out.push_str(&format!("[{index}]"));
            }
            P::Map { parent, key } => {
                walk(parent, out);
                if !out.is_empty() {
                    out.push('.');
                }
                out.push_str(key);
            }
            // Option and newtype layers are serde's, not the file's.
            P::Some { parent } | P::NewtypeStruct { parent } | P::NewtypeVariant { parent } => {
                walk(parent, out)
            }
        }
    }
    let mut out = String::new();
    walk(path, &mut out);
    out
}

/// One line: "line L, column C: what toml said" (toml's own rendering spans several lines).
pub(super) fn describe_toml_error(error: &toml::de::Error, text: &str) -> String {
    let message = error
        .message()
        .lines()
        .map(str::trim)
        .filter(|l| !l.is_empty())
        .collect::<Vec<_>>()
        .join("; ");
    let message = friendly_types(&message);
    let Some(span) = error.span() else {
        return message;
    };
    let start = span.start.min(text.len());
    let before = text.get(..start).unwrap_or(text);
    let line = before.matches('\n').count() + 1;
    let line_start = before.rfind('\n').map_or(0, |i| i + 1);
    let column = before[line_start..].chars().count() + 1;
    // Quote the offending line: for type errors it is what names the key.
    // Control characters (NUL bytes of a file that is no scene) are quoted escaped, so the
    // excerpt stays printable.
    let content: String = text[line_start..]
        .lines()
        .next()
        .unwrap_or("")
        .trim()
        .chars()
        .flat_map(|c| {
            let escaped: Vec<char> = if c.is_control() {
                c.escape_default().collect()
            } else {
                vec![c]
            };
            escaped
        })
        .collect();
    if content.is_empty() {
        format!("line {line}, column {column}: {message}")
    } else {
        let content: String = if content.chars().count() > 60 {
            content.chars().take(57).chain("...".chars()).collect()
        } else {
            content
        };
        format!("line {line}, column {column}: {message} (in `{content}`)")
    }
}

/// Replaces serde's Rust type names in `message` with TOML's words.
fn friendly_types(message: &str) -> String {
    const NAMES: [(&str, &str); 12] = [
        ("expected i64", "expected an integer"),
        ("expected f64", "expected a number"),
        ("expected a sequence", "expected an array"),
        ("expected struct RawScene", "expected a table"),
        ("expected struct RawVolume", "expected a table"),
        ("expected struct RawTransfer", "expected a table"),
        ("expected struct RawCamera", "expected a table"),
        ("expected struct RawRender", "expected a table"),
        ("expected struct RawShading", "expected a table"),
        ("expected struct RawShadow", "expected a table"),
        ("expected struct RawOpaque", "expected a table"),
        ("invalid type: sequence", "invalid type: array"),
    ];
    NAMES
        .iter()
        .fold(message.to_owned(), |m, (from, to)| m.replace(from, to))
}
