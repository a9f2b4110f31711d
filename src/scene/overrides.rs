//! The command-line overrides of a scene's keys, and the one table of them ([`OVERRIDE_KEYS`])
//! that `dvr sweep --vary` and `dvr bench` read instead of each listing the keys again.

use super::validate::{
    check_count, check_lod, check_lod_scale, check_step, check_termination, check_tolerance,
    parse_named,
};
use super::{Scene, MAX_IMAGE_SIDE, MAX_SLICES};
use crate::error::{Error, Result};
use crate::model::{Method, Sampling};
use crate::volume::bricks::BrickSize;

/// Command-line flags that replace the scene's keys of the same name.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Overrides {
    pub method: Option<String>,
    pub compositing: Option<String>,
    pub step: Option<f64>,
    pub slices: Option<u32>,
    pub framebuffer: Option<String>,
    pub width: Option<u32>,
    pub height: Option<u32>,
    pub early_termination: Option<f64>,
    pub empty_space_skipping: Option<bool>,
    pub jitter: Option<bool>,
    /// `transfer.classification`.
    pub classification: Option<String>,
    /// Degrees the camera turns about its up vector through its target (`--azimuth`).
    pub azimuth: Option<f64>,
    pub slice2d_correction: Option<bool>,
    /// `render.tolerance`.
    pub tolerance: Option<f64>,
    /// `volume.bricks`: `auto`, `true` or `false`.
    pub bricks: Option<String>,
    /// `volume.brick_size`.
    pub brick_size: Option<u32>,
    /// `render.lod`: `auto` or a level.
    pub lod: Option<String>,
    /// `render.lod_scale`.
    pub lod_scale: Option<f64>,
}

/// One key the command line may override: its name (`--vary NAME=..`, the scene key's last
/// part), its flag, how a value in text sets it, and whether overrides give it.
#[derive(Clone, Copy)]
pub struct OverrideKey {
    pub name: &'static str,
    pub flag: &'static str,
    /// Sets the key in `Overrides` from `value` (a number, name or `true`/`false`).
    pub set: fn(&mut Overrides, &str) -> Result<()>,
    pub given: fn(&Overrides) -> bool,
    /// Whether it belongs to a scene's rendering (the method, sampling, classification and the
    /// ray casters' options); the image size and the framebuffer format also configure
    /// `dvr bench --fill-rate`.
    pub scene_only: bool,
}

impl std::fmt::Debug for OverrideKey {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.flag)
    }
}

/// `value` as a `T`, or an error naming `name`.
fn parsed<T: std::str::FromStr>(name: &str, value: &str) -> Result<T> {
    value
        .parse()
        .map_err(|_| Error::invalid(format!("{name}: cannot parse {value:?}")))
}

/// Every key the command line overrides, in the order `--help` lists them. Which methods use
/// which is docs/MODEL.md §8's table; `headless::unused_settings` warns where one does not.
pub const OVERRIDE_KEYS: [OverrideKey; 18] = [
    OverrideKey {
        name: "method",
        flag: "--method",
        set: |o, v| {
            o.method = Some(v.to_owned());
            Ok(())
        },
        given: |o| o.method.is_some(),
        scene_only: true,
    },
    OverrideKey {
        name: "compositing",
        flag: "--compositing",
        set: |o, v| {
            o.compositing = Some(v.to_owned());
            Ok(())
        },
        given: |o| o.compositing.is_some(),
        scene_only: true,
    },
    OverrideKey {
        name: "step",
        flag: "--step",
        set: |o, v| {
            o.step = Some(parsed("step", v)?);
            Ok(())
        },
        given: |o| o.step.is_some(),
        scene_only: true,
    },
    OverrideKey {
        name: "slices",
        flag: "--slices",
        set: |o, v| {
            o.slices = Some(parsed("slices", v)?);
            Ok(())
        },
        given: |o| o.slices.is_some(),
        scene_only: true,
    },
    OverrideKey {
        name: "framebuffer",
        flag: "--framebuffer",
        set: |o, v| {
            o.framebuffer = Some(v.to_owned());
            Ok(())
        },
        given: |o| o.framebuffer.is_some(),
        scene_only: false,
    },
    OverrideKey {
        name: "early_termination",
        flag: "--early-termination",
        set: |o, v| {
            o.early_termination = Some(parsed("early_termination", v)?);
            Ok(())
        },
        given: |o| o.early_termination.is_some(),
        scene_only: true,
    },
    OverrideKey {
        name: "empty_space_skipping",
        flag: "--empty-space-skipping",
        set: |o, v| {
            o.empty_space_skipping = Some(parsed("empty_space_skipping", v)?);
            Ok(())
        },
        given: |o| o.empty_space_skipping.is_some(),
        scene_only: true,
    },
    OverrideKey {
        name: "bricks",
        flag: "--bricks",
        set: |o, v| {
            o.bricks = Some(v.to_owned());
            Ok(())
        },
        given: |o| o.bricks.is_some(),
        scene_only: true,
    },
    OverrideKey {
        name: "brick_size",
        flag: "--brick-size",
        set: |o, v| {
            o.brick_size = Some(parsed("brick_size", v)?);
            Ok(())
        },
        given: |o| o.brick_size.is_some(),
        scene_only: true,
    },
    OverrideKey {
        name: "lod",
        flag: "--lod",
        set: |o, v| {
            o.lod = Some(v.to_owned());
            Ok(())
        },
        given: |o| o.lod.is_some(),
        scene_only: true,
    },
    OverrideKey {
        name: "lod_scale",
        flag: "--lod-scale",
        set: |o, v| {
            o.lod_scale = Some(parsed("lod_scale", v)?);
            Ok(())
        },
        given: |o| o.lod_scale.is_some(),
        scene_only: true,
    },
    OverrideKey {
        name: "jitter",
        flag: "--jitter",
        set: |o, v| {
            o.jitter = Some(parsed("jitter", v)?);
            Ok(())
        },
        given: |o| o.jitter.is_some(),
        scene_only: true,
    },
    OverrideKey {
        name: "slice2d_correction",
        flag: "--slice2d-correction",
        set: |o, v| {
            o.slice2d_correction = Some(parsed("slice2d_correction", v)?);
            Ok(())
        },
        given: |o| o.slice2d_correction.is_some(),
        scene_only: true,
    },
    OverrideKey {
        name: "tolerance",
        flag: "--tolerance",
        set: |o, v| {
            o.tolerance = Some(parsed("tolerance", v)?);
            Ok(())
        },
        given: |o| o.tolerance.is_some(),
        scene_only: true,
    },
    OverrideKey {
        name: "width",
        flag: "--width",
        set: |o, v| {
            o.width = Some(parsed("width", v)?);
            Ok(())
        },
        given: |o| o.width.is_some(),
        scene_only: false,
    },
    OverrideKey {
        name: "height",
        flag: "--height",
        set: |o, v| {
            o.height = Some(parsed("height", v)?);
            Ok(())
        },
        given: |o| o.height.is_some(),
        scene_only: false,
    },
    OverrideKey {
        name: "classification",
        flag: "--classification",
        set: |o, v| {
            o.classification = Some(v.to_owned());
            Ok(())
        },
        given: |o| o.classification.is_some(),
        scene_only: true,
    },
    OverrideKey {
        name: "azimuth",
        flag: "--azimuth",
        set: |o, v| {
            o.azimuth = Some(parsed("azimuth", v)?);
            Ok(())
        },
        given: |o| o.azimuth.is_some(),
        scene_only: true,
    },
];

/// The key called `name` (a `-` may stand for `_`).
pub fn override_key(name: &str) -> Option<&'static OverrideKey> {
    let name = name.replace('-', "_");
    OVERRIDE_KEYS.iter().find(|k| k.name == name)
}

impl Scene {
    /// Applies command-line flags. `--step` replaces the scene's slices and vice versa; giving
    /// both is an error. Errors name the flag.
    pub fn apply(&mut self, o: &Overrides) -> Result<()> {
        if o.step.is_some() && o.slices.is_some() {
            return Err(Error::invalid(
                "--step and --slices are alternatives: give only one",
            ));
        }
        // Validate everything before changing anything, so a failed apply leaves the scene as
        // it was.
        let mut next = self.render.clone();
        let mut camera = self.camera;
        let bricks = match &o.bricks {
            Some(word) => word.parse()?,
            None => self.bricks,
        };
        let brick_size = match o.brick_size {
            Some(n) => BrickSize::new(n)?,
            None => self.brick_size,
        };
        let classification = match &o.classification {
            Some(name) => parse_named("--classification", name).map_err(Error::Invalid)?,
            None => self.classification,
        };
        if let Some(method) = &o.method {
            next.method = Method::parse_for("--method", method)?;
        }
        if let Some(name) = &o.compositing {
            next.compositing = parse_named("--compositing", name).map_err(Error::Invalid)?;
        }
        if let Some(step) = o.step {
            next.sampling = Sampling::Step(check_step("--step", step).map_err(Error::Invalid)?);
        }
        if let Some(slices) = o.slices {
            next.sampling = Sampling::Slices(
                check_count("--slices", i64::from(slices), MAX_SLICES).map_err(Error::Invalid)?,
            );
        }
        if let Some(name) = &o.framebuffer {
            next.framebuffer = parse_named("--framebuffer", name).map_err(Error::Invalid)?;
        }
        if let Some(value) = o.early_termination {
            next.early_termination =
                check_termination("--early-termination", value).map_err(Error::Invalid)?;
        }
        if let Some(on) = o.empty_space_skipping {
            next.empty_space_skipping = on;
        }
        if let Some(on) = o.slice2d_correction {
            next.slice2d_correction = on;
        }
        if let Some(tolerance) = o.tolerance {
            next.tolerance =
                Some(check_tolerance("--tolerance", tolerance).map_err(Error::Invalid)?);
        }
        for (key, present) in [
            ("early_termination", o.early_termination.is_some()),
            ("empty_space_skipping", o.empty_space_skipping.is_some()),
            ("slice2d_correction", o.slice2d_correction.is_some()),
            ("step", o.step.is_some() || o.slices.is_some()),
            ("framebuffer", o.framebuffer.is_some()),
        ] {
            if present && !next.given.contains(&key) {
                next.given.push(key);
            }
        }
        if let Some(on) = o.jitter {
            next.jitter = on;
        }
        if let Some(word) = &o.lod {
            next.lod = check_lod("--lod", word).map_err(Error::Invalid)?;
        }
        if let Some(scale) = o.lod_scale {
            next.lod_scale = check_lod_scale("--lod-scale", scale).map_err(Error::Invalid)?;
        }
        if let Some(width) = o.width {
            camera.width =
                check_count("--width", i64::from(width), MAX_IMAGE_SIDE).map_err(Error::Invalid)?;
        }
        if let Some(height) = o.height {
            camera.height = check_count("--height", i64::from(height), MAX_IMAGE_SIDE)
                .map_err(Error::Invalid)?;
        }
        if let Some(degrees) = o.azimuth {
            if !degrees.is_finite() {
                return Err(Error::invalid(format!(
                    "--azimuth {degrees} must be a finite number of degrees"
                )));
            }
            camera = camera.orbited(degrees);
        }
        camera.validate()?;
        self.render = next;
        self.camera = camera;
        self.classification = classification;
        self.bricks = bricks;
        self.brick_size = brick_size;
        Ok(())
    }
}
