//! Stage two of parsing: every key checked, with a message that names it and says what would
//! fix it. Errors are plain messages here; `Scene::parse` attaches the file.

use std::path::Path;
use std::str::FromStr;

use glam::DVec3;

use super::schema::*;
use super::*;
use crate::camera::{Projection, MIN_FOV_Y};
use crate::error::Short;
use crate::transfer::{DEFAULT_OPACITY_UNIT, MAX_COLOUR, OPACITY_UNIT_RANGE};
use crate::volume::synthetic::MAX_VOXELS;

pub(super) type Check<T> = std::result::Result<T, String>;

/// The largest Blinn-Phong exponent: `pow(x, n)` of any `x` in `[0, 1]` is then defined in f32.
const MAX_SHININESS: f64 = 1e6;

pub(super) fn build(raw: RawScene, base_dir: &Path, warnings: &mut Vec<String>) -> Check<Scene> {
    let bricking = raw.volume.as_ref().map(build_bricking).transpose()?;
    let (bricks, brick_size) = bricking.unwrap_or((Bricking::Auto, BrickSize::DEFAULT));
    let (volume, window) = build_volume(raw.volume, base_dir, warnings)?;
    let (transfer, classification, classified_format) = build_transfer(raw.transfer)?;
    let camera = build_camera(raw.camera, warnings)?;
    let mut render = build_render(raw.render)?;
    let mut shading = raw.shading.map(build_shading).transpose()?;
    let shadow = raw.shadow.map(build_shadow).transpose()?;
    if let (Some(shading), Some(shadow)) = (&mut shading, &shadow) {
        one_light(shading, shadow)?;
    }
    let opaque = raw
        .opaque
        .unwrap_or_default()
        .into_iter()
        .enumerate()
        .map(|(index, quad)| build_opaque(index, quad))
        .collect::<Check<Vec<_>>>()?;
    if !render.given.contains(&"early_termination") {
        render.early_termination =
            super::default_early_termination(&transfer, render.background, &opaque);
    }
    Ok(Scene {
        volume,
        window,
        bricks,
        brick_size,
        transfer,
        classification,
        classified_format,
        camera,
        render,
        shading,
        shadow,
        opaque,
        warnings: Vec::new(),
        base_dir: base_dir.to_path_buf(),
    })
}

fn build_volume(
    raw: Option<RawVolume>,
    base_dir: &Path,
    warnings: &mut Vec<String>,
) -> Check<(VolumeSource, Option<[f64; 2]>)> {
    let names = Synthetic::ALL.map(Synthetic::name).join(", ");
    let raw = raw.ok_or_else(|| {
        format!("missing [volume] table: give `path` (a volume file) or `synthetic` ({names})")
    })?;
    let source = match (raw.path, raw.synthetic) {
        (Some(_), Some(_)) => {
            return Err("volume: give exactly one of `path` or `synthetic`, not both".to_owned())
        }
        (None, None) => {
            return Err(format!(
                "volume needs `path` (a volume file) or `synthetic` ({names})"
            ))
        }
        (Some(path), None) => {
            if path.trim().is_empty() {
                return Err("volume.path must not be empty".to_owned());
            }
            if raw.size.is_some() {
                return Err(
                    "volume.size only applies to synthetic volumes (a file has its own dims)"
                        .to_owned(),
                );
            }
            // Path::join keeps an absolute path as it is.
            VolumeSource::File(base_dir.join(path))
        }
        (None, Some(name)) => VolumeSource::Synthetic {
            kind: parse_named("volume.synthetic", &name)?,
            size: match raw.size {
                Some(size) => check_size(&size)?,
                None => [64; 3],
            },
        },
    };
    let mut window = match raw.window {
        Some(w) => {
            let [lo, hi] = <[f64; 2]>::try_from(w.as_slice()).map_err(|_| {
                format!(
                    "volume.window must be two numbers [lo, hi], it has {}",
                    w.len()
                )
            })?;
            if !(lo.is_finite() && hi.is_finite()) {
                return Err(format!(
                    "volume.window [{lo}, {hi}] must be two finite numbers"
                ));
            }
            if !(hi - lo).is_finite() {
                return Err(format!(
                    "volume.window [{lo}, {hi}] is wider than f64 can hold (hi - lo overflows)"
                ));
            }
            Some([lo, hi])
        }
        None => None,
    };
    if window.is_some() && matches!(source, VolumeSource::Synthetic { .. }) {
        warnings.push(
            "volume.window is ignored for a synthetic volume (its window is fixed to [0, 1])"
                .to_owned(),
        );
        window = None;
    }
    Ok((source, window))
}

/// `volume.bricks` and `volume.brick_size`.
fn build_bricking(raw: &RawVolume) -> Check<(Bricking, BrickSize)> {
    let bricks = match &raw.bricks {
        None => Bricking::Auto,
        Some(RawBricks::Flag(true)) => Bricking::Always,
        Some(RawBricks::Flag(false)) => Bricking::Never,
        Some(RawBricks::Word(word)) => word.parse().map_err(|e: Error| e.to_string())?,
    };
    let size = match raw.brick_size {
        None => BrickSize::DEFAULT,
        Some(n) => BrickSize::from_i64(n).map_err(|e| e.to_string())?,
    };
    Ok((bricks, size))
}

fn check_size(size: &[i64]) -> Check<[u32; 3]> {
    if size.len() != 3 {
        return Err(format!(
            "volume.size must be three integers [nx, ny, nz], it has {}",
            size.len()
        ));
    }
    let mut dims = [0u32; 3];
    for (axis, &n) in size.iter().enumerate() {
        dims[axis] = check_count(&format!("volume.size[{axis}]"), n, MAX_SYNTHETIC_SIDE)?;
    }
    let voxels: u64 = dims.iter().map(|&n| u64::from(n)).product();
    if voxels > MAX_VOXELS {
        return Err(format!(
            "volume.size {dims:?} has {voxels} voxels, more than the {MAX_VOXELS} a synthetic volume may have"
        ));
    }
    Ok(dims)
}

fn build_transfer(
    raw: Option<RawTransfer>,
) -> Check<(TransferFunction, Classification, ClassifiedFormat)> {
    const NEED_POINTS: &str = "transfer.points is required: a list of [x, r, g, b, a] rows";
    let raw = raw.ok_or_else(|| format!("missing [transfer] table; {NEED_POINTS}"))?;
    let rows = raw.points.ok_or_else(|| NEED_POINTS.to_owned())?;
    if rows.is_empty() {
        return Err("transfer.points must have at least one [x, r, g, b, a] row".to_owned());
    }
    let mut points = Vec::with_capacity(rows.len());
    for (index, row) in rows.iter().enumerate() {
        let key = format!("transfer.points[{index}]");
        let point = <[f64; 5]>::try_from(row.as_slice()).map_err(|_| {
            format!(
                "{key} must have 5 numbers [x, r, g, b, a], it has {}",
                row.len()
            )
        })?;
        if point.iter().any(|v| !v.is_finite()) {
            return Err(format!("{key} contains a non-finite number"));
        }
        let [x, r, g, b, a] = point;
        if !(0.0..=1.0).contains(&x) || !(0.0..=1.0).contains(&a) {
            return Err(format!("{key}: x and a must lie in [0, 1]"));
        }
        if [r, g, b].iter().any(|&c| c < 0.0) {
            return Err(format!(
                "{key}: r, g and b must not be negative (they may exceed 1)"
            ));
        }
        if [r, g, b].iter().any(|&c| c > MAX_COLOUR) {
            return Err(format!(
                "{key}: r, g and b must not exceed {MAX_COLOUR:e} (f32 products would overflow)"
            ));
        }
        if let Some(previous) = points.last().map(|p: &[f64; 5]| p[0]) {
            if point[0] < previous {
                return Err(format!(
                    "{key}: x values must be sorted (x = {} comes after {previous})",
                    point[0]
                ));
            }
        }
        points.push(point);
    }
    let unit = match raw.opacity_unit {
        Some(u) if !(OPACITY_UNIT_RANGE[0]..=OPACITY_UNIT_RANGE[1]).contains(&u) => {
            return Err(format!(
                "transfer.opacity_unit must lie in [{:e}, {:e}] box units, got {}",
                OPACITY_UNIT_RANGE[0],
                OPACITY_UNIT_RANGE[1],
                Short(u)
            ))
        }
        Some(u) => u,
        None => DEFAULT_OPACITY_UNIT,
    };
    let classification = match raw.classification {
        Some(name) => parse_named("transfer.classification", &name)?,
        None => Classification::Post,
    };
    let classified_format = match raw.classified_format {
        Some(name) => parse_named("transfer.classified_format", &name)?,
        None => ClassifiedFormat::default(),
    };
    // The checks above cover TransferFunction's; this maps any it adds later.
    let tf = TransferFunction::from_rows(&points, unit).map_err(|e| format!("transfer: {e}"))?;
    Ok((tf, classification, classified_format))
}

fn build_camera(raw: Option<RawCamera>, warnings: &mut Vec<String>) -> Check<Camera> {
    let raw = raw.unwrap_or_default();
    let vec3_or = |key: &str, v: Option<Vec<f64>>, default: DVec3| match v {
        Some(v) => vec3(key, &v).map(DVec3::from_array),
        None => Ok(default),
    };
    let eye = vec3_or("camera.eye", raw.eye, DVec3::new(0.0, 0.0, 2.5))?;
    let target = vec3_or("camera.target", raw.target, DVec3::ZERO)?;
    let up = vec3_or("camera.up", raw.up, DVec3::Y)?;
    let orthographic = match raw.projection.as_deref() {
        None | Some("perspective") => false,
        Some("orthographic") => true,
        Some(other) => {
            return Err(format!(
                "camera.projection: unknown projection `{other}` (expected one of: perspective, orthographic)"
            ))
        }
    };
    let projection = if orthographic {
        if raw.fov_y.is_some() {
            warnings.push("camera.fov_y is ignored by an orthographic camera".to_owned());
        }
        let height = raw.ortho_height.unwrap_or(1.2);
        if !(height > 0.0 && height.is_finite()) {
            return Err(format!(
                "camera.ortho_height must be positive and finite, got {}",
                Short(height)
            ));
        }
        Projection::Orthographic { height }
    } else {
        if raw.ortho_height.is_some() {
            warnings.push(
                "camera.ortho_height is ignored by a perspective camera (set projection = \"orthographic\")"
                    .to_owned(),
            );
        }
        let fov_y = raw.fov_y.unwrap_or(30.0);
        if !(MIN_FOV_Y..180.0).contains(&fov_y) {
            return Err(format!(
                "camera.fov_y must lie in [{MIN_FOV_Y:e}, 180) degrees (narrower views lose the f32 projection's precision), got {}",
                Short(fov_y)
            ));
        }
        Projection::Perspective { fov_y }
    };
    let width = check_count("camera.width", raw.width.unwrap_or(256), MAX_IMAGE_SIDE)?;
    let height = check_count("camera.height", raw.height.unwrap_or(256), MAX_IMAGE_SIDE)?;
    let camera = Camera {
        eye,
        target,
        up,
        projection,
        width,
        height,
    };
    camera.validate().map_err(|e| e.to_string())?;
    Ok(camera)
}

fn build_render(raw: Option<RawRender>) -> Check<RenderSettings> {
    let defaults = RenderSettings::default();
    let Some(raw) = raw else {
        return Ok(defaults);
    };
    let sampling = match (raw.step, raw.slices) {
        (Some(_), Some(_)) => {
            return Err("render.step and render.slices are alternatives: give only one".to_owned())
        }
        (Some(step), None) => Sampling::Step(check_step("render.step", step)?),
        (None, Some(slices)) => Sampling::Slices(check_count("render.slices", slices, MAX_SLICES)?),
        (None, None) => defaults.sampling,
    };
    let given = [
        ("early_termination", raw.early_termination.is_some()),
        ("empty_space_skipping", raw.empty_space_skipping.is_some()),
        ("slice2d_correction", raw.slice2d_correction.is_some()),
        ("step", raw.step.is_some() || raw.slices.is_some()),
        ("framebuffer", raw.framebuffer.is_some()),
    ]
    .into_iter()
    .filter_map(|(key, present)| present.then_some(key))
    .collect();
    Ok(RenderSettings {
        given,
        method: match raw.method {
            Some(method) => parse_named("render.method", method.trim())?,
            None => defaults.method,
        },
        compositing: match raw.compositing {
            Some(name) => parse_named("render.compositing", &name)?,
            None => defaults.compositing,
        },
        sampling,
        background: match raw.background {
            Some(bg) => {
                let bg = vec3("render.background", &bg)?;
                if bg.iter().any(|c| c.abs() > MAX_COLOUR) {
                    return Err(format!(
                        "render.background {bg:?} must lie within {MAX_COLOUR:e} of 0"
                    ));
                }
                bg
            }
            None => defaults.background,
        },
        framebuffer: match raw.framebuffer {
            Some(name) => parse_named("render.framebuffer", &name)?,
            None => defaults.framebuffer,
        },
        early_termination: match raw.early_termination {
            Some(v) => check_termination("render.early_termination", v)?,
            None => defaults.early_termination,
        },
        empty_space_skipping: raw
            .empty_space_skipping
            .unwrap_or(defaults.empty_space_skipping),
        tolerance: raw
            .tolerance
            .map(|t| check_tolerance("render.tolerance", t))
            .transpose()?,
        lod: match raw.lod {
            None => defaults.lod,
            Some(RawLod::Word(word)) if word == "auto" => Lod::Auto,
            Some(RawLod::Level(level)) => {
                Lod::Level(u32::try_from(level).map_err(|_| {
                    format!("render.lod {level} must be \"auto\" or a level from 0")
                })?)
            }
            Some(RawLod::Word(word)) => {
                return Err(format!(
                    "render.lod `{word}` must be \"auto\" or a level from 0"
                ))
            }
        },
        lod_scale: match raw.lod_scale {
            Some(scale) if scale.is_finite() && scale > 0.0 => scale,
            Some(scale) => {
                return Err(format!(
                    "render.lod_scale {scale} must be a positive number of pixels"
                ))
            }
            None => defaults.lod_scale,
        },
        jitter: raw.jitter.unwrap_or(defaults.jitter),
        slice2d_correction: raw
            .slice2d_correction
            .unwrap_or(defaults.slice2d_correction),
        jitter_seed: match raw.jitter_seed {
            Some(seed) => u32::try_from(seed).map_err(|_| {
                format!(
                    "render.jitter_seed must lie in [0, {}], got {seed}",
                    u32::MAX
                )
            })?,
            None => defaults.jitter_seed,
        },
    })
}

fn build_shading(raw: RawShading) -> Check<Shading> {
    let d = Shading::default();
    Ok(Shading {
        ambient: non_negative("shading.ambient", raw.ambient.unwrap_or(d.ambient))?,
        diffuse: non_negative("shading.diffuse", raw.diffuse.unwrap_or(d.diffuse))?,
        specular: non_negative("shading.specular", raw.specular.unwrap_or(d.specular))?,
        shininess: match raw.shininess.unwrap_or(d.shininess) {
            s if (0.0..=MAX_SHININESS).contains(&s) => s,
            s => {
                return Err(format!(
                    "shading.shininess must lie in [0, {MAX_SHININESS:e}], got {s}"
                ))
            }
        },
        gradients: match raw.gradients {
            Some(name) => parse_named("shading.gradients", &name)?,
            None => d.gradients,
        },
        light_dir: match raw.light_dir {
            Some(v) => {
                let v = vec3("shading.light_dir", &v)?;
                if DVec3::from_array(v).length() < 1e-12 {
                    return Err("shading.light_dir must not be the zero vector".to_owned());
                }
                Some(v)
            }
            None => None,
        },
    })
}

/// With a `[shadow]` table its light is the scene's one light (docs/MODEL.md §5): an absent
/// `shading.light_dir` becomes the shadow's, and a different direction is an error.
fn one_light(shading: &mut Shading, shadow: &Shadow) -> Check<()> {
    let shadow_dir = DVec3::from_array(shadow.light_dir).normalize();
    match shading.light_dir {
        None => shading.light_dir = Some(shadow.light_dir),
        Some(dir) if DVec3::from_array(dir).normalize().abs_diff_eq(shadow_dir, 1e-9) => {}
        Some(dir) => {
            return Err(format!(
                "shading.light_dir {dir:?} differs from shadow.light_dir {:?}: with a [shadow] \
                 table its light is the light; give the same direction or leave shading.light_dir out",
                shadow.light_dir
            ))
        }
    }
    Ok(())
}

/// `opaque[index]`: four corners in order around a planar convex quad, and its colour.
fn build_opaque(index: usize, raw: RawOpaque) -> Check<OpaqueQuad> {
    let key = format!("opaque[{index}]");
    let rows = raw.corners.ok_or_else(|| {
        format!("{key}.corners is required: four [x, y, z] corners in order around the quad")
    })?;
    if rows.len() != 4 {
        return Err(format!(
            "{key}.corners must be four [x, y, z] corners, it has {}",
            rows.len()
        ));
    }
    let mut corners = [DVec3::ZERO; 4];
    for (i, row) in rows.iter().enumerate() {
        corners[i] = DVec3::from_array(vec3(&format!("{key}.corners[{i}]"), row)?);
    }
    let color = match raw.color {
        Some(c) => vec3(&format!("{key}.color"), &c)?,
        None => return Err(format!("{key}.color is required: [r, g, b]")),
    };
    OpaqueQuad::new(corners, color).map_err(|e| format!("{key}: {e}"))
}

fn build_shadow(raw: RawShadow) -> Check<Shadow> {
    let light_dir = raw
        .light_dir
        .ok_or_else(|| "shadow.light_dir is required: the direction the light shines in, e.g. [-1.0, -1.0, -1.0]".to_owned())?;
    let light_dir = vec3("shadow.light_dir", &light_dir)?;
    if DVec3::from_array(light_dir).length() < 1e-12 {
        return Err("shadow.light_dir must not be the zero vector".to_owned());
    }
    let light_color = match raw.light_color {
        Some(c) => vec3("shadow.light_color", &c)?,
        None => [1.0; 3],
    };
    if light_color
        .iter()
        .any(|&c| !(0.0..=crate::transfer::MAX_COLOUR).contains(&c))
    {
        return Err(format!(
            "shadow.light_color {light_color:?} must lie in [0, {:e}]",
            crate::transfer::MAX_COLOUR
        ));
    }
    Ok(Shadow {
        light_dir,
        light_color,
        ambient: non_negative("shadow.ambient", raw.ambient.unwrap_or(0.2))?,
        light_resolution: match raw.light_resolution {
            Some(size) => {
                let [w, h] = <[i64; 2]>::try_from(size.as_slice()).map_err(|_| {
                    format!(
                        "shadow.light_resolution must be [width, height], it has {} numbers",
                        size.len()
                    )
                })?;
                Some([
                    check_count("shadow.light_resolution[0]", w, MAX_IMAGE_SIDE)?,
                    check_count("shadow.light_resolution[1]", h, MAX_IMAGE_SIDE)?,
                ])
            }
            None => None,
        },
    })
}

// ---------------------------------------------------------------------------------------------
// Shared checks; `key` is a scene key or a command-line flag.

fn vec3(key: &str, v: &[f64]) -> Check<[f64; 3]> {
    let v = <[f64; 3]>::try_from(v)
        .map_err(|_| format!("{key} must be three numbers [x, y, z], it has {}", v.len()))?;
    if v.iter().any(|c| !c.is_finite()) {
        return Err(format!("{key} {v:?} must be finite"));
    }
    Ok(v)
}

/// A colour or coefficient: in `[0, MAX_COLOUR]`, where f32 products stay finite.
fn non_negative(key: &str, v: f64) -> Check<f64> {
    let most = crate::transfer::MAX_COLOUR;
    if (0.0..=most).contains(&v) {
        Ok(v)
    } else {
        Err(format!("{key} must lie in [0, {most:e}], got {}", Short(v)))
    }
}

pub(super) fn check_count(key: &str, n: i64, max: u32) -> Check<u32> {
    match u32::try_from(n) {
        Ok(n) if (1..=max).contains(&n) => Ok(n),
        _ => Err(format!("{key} must be between 1 and {max}, got {n}")),
    }
}

pub(super) fn check_step(key: &str, step: f64) -> Check<f64> {
    if step.is_finite() && step >= MIN_STEP {
        Ok(step)
    } else {
        Err(format!(
            "{key} must be a finite distance of at least {MIN_STEP} box units, got {}",
            Short(step)
        ))
    }
}

/// An early-termination opacity: in (0, 1], 1 meaning off.
pub(super) fn check_termination(key: &str, value: f64) -> Check<f64> {
    if value.is_finite() && value > 0.0 && value <= 1.0 {
        Ok(value)
    } else {
        Err(format!(
            "{key} must lie in (0, 1] (1 turns it off), got {}",
            Short(value)
        ))
    }
}

/// A tolerance (docs/MODEL.md §8): an absolute error, positive and finite.
pub(super) fn check_tolerance(key: &str, value: f64) -> Check<f64> {
    if value.is_finite() && value > 0.0 {
        Ok(value)
    } else {
        Err(format!(
            "{key} must be a positive, finite error (e.g. 0.002), got {}",
            Short(value)
        ))
    }
}

/// Parses a name-keyed enum, prefixing its error with the key.
/// `key`'s level of detail: `auto` (or `` `auto` ``, as a scene file's string is quoted), or
/// a level from 0.
pub(super) fn check_lod(key: &str, value: &str) -> Check<Lod> {
    if value.trim_matches('`') == "auto" {
        return Ok(Lod::Auto);
    }
    value
        .parse()
        .map(Lod::Level)
        .map_err(|_| format!("{key} {value} must be \"auto\" or a level from 0"))
}

/// `key`'s pixels a voxel may cover: positive and finite.
pub(super) fn check_lod_scale(key: &str, scale: f64) -> Check<f64> {
    if scale.is_finite() && scale > 0.0 {
        Ok(scale)
    } else {
        Err(format!("{key} {scale} must be a positive number of pixels"))
    }
}

pub(super) fn parse_named<T: FromStr<Err = Error>>(key: &str, name: &str) -> Check<T> {
    name.parse().map_err(|e: Error| format!("{key}: {e}"))
}
