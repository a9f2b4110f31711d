//! A scene written back as a scene file: what `dvr view` saves with `s` so that any view can be
//! rendered again headless (`dvr render`). Parsing the text gives the same scene back, except
//! for its warnings and base directory: the volume's path is absolute, keys the defaults fill
//! in are written only where the scene gave them (so a reparse chooses the same defaults and
//! warns of the same unused settings), and numbers are written in Rust's shortest round-trip
//! form.

use toml::{Table, Value};

use super::{Scene, VolumeSource};
use crate::camera::Projection;
use crate::model::Sampling;

impl Scene {
    /// The scene as scene-file text (docs/MODEL.md §8), relative paths made absolute.
    pub fn to_toml(&self) -> String {
        let mut file = Table::new();
        file.insert("volume".into(), Value::Table(self.volume_table()));
        file.insert("transfer".into(), Value::Table(self.transfer_table()));
        file.insert("camera".into(), Value::Table(self.camera_table()));
        file.insert("render".into(), Value::Table(self.render_table()));
        if let Some(shading) = &self.shading {
            let mut table = Table::new();
            for (key, value) in [
                ("ambient", shading.ambient),
                ("diffuse", shading.diffuse),
                ("specular", shading.specular),
                ("shininess", shading.shininess),
            ] {
                table.insert(key.into(), Value::Float(value));
            }
            table.insert("gradients".into(), shading.gradients.name().into());
            // With a [shadow] table, parsing takes its light as the shading's.
            if let Some(dir) = shading.light_dir.filter(|_| self.shadow.is_none()) {
                table.insert("light_dir".into(), floats(&dir));
            }
            file.insert("shading".into(), Value::Table(table));
        }
        if let Some(shadow) = &self.shadow {
            let mut table = Table::new();
            table.insert("light_dir".into(), floats(&shadow.light_dir));
            table.insert("light_color".into(), floats(&shadow.light_color));
            table.insert("ambient".into(), Value::Float(shadow.ambient));
            if let Some([w, h]) = shadow.light_resolution {
                table.insert(
                    "light_resolution".into(),
                    Value::Array(vec![i64::from(w).into(), i64::from(h).into()]),
                );
            }
            file.insert("shadow".into(), Value::Table(table));
        }
        if !self.opaque.is_empty() {
            let quads = self
                .opaque
                .iter()
                .map(|quad| {
                    let mut table = Table::new();
                    let corners = quad.corners.iter().map(|c| floats(&c.to_array()));
                    table.insert("corners".into(), Value::Array(corners.collect()));
                    table.insert("color".into(), floats(&quad.color));
                    Value::Table(table)
                })
                .collect();
            file.insert("opaque".into(), Value::Array(quads));
        }
        // A table of plain values always serialises.
        toml::to_string(&file).unwrap_or_default()
    }

    fn volume_table(&self) -> Table {
        let mut table = Table::new();
        match &self.volume {
            VolumeSource::File(path) => {
                let absolute = std::path::absolute(path).unwrap_or_else(|_| path.clone());
                table.insert(
                    "path".into(),
                    absolute.to_string_lossy().into_owned().into(),
                );
            }
            VolumeSource::Synthetic { kind, size } => {
                table.insert("synthetic".into(), kind.name().into());
                let size = size.iter().map(|&n| Value::Integer(i64::from(n)));
                table.insert("size".into(), Value::Array(size.collect()));
            }
        }
        if let Some(window) = &self.window {
            table.insert("window".into(), floats(window));
        }
        table.insert("bricks".into(), keyword(&self.bricks));
        table.insert(
            "brick_size".into(),
            Value::Integer(i64::from(self.brick_size.voxels())),
        );
        table
    }

    fn transfer_table(&self) -> Table {
        let mut table = Table::new();
        let points = self.transfer.points().iter().map(|p| {
            let [r, g, b, a] = p.rgba;
            floats(&[p.x, r, g, b, a])
        });
        table.insert("points".into(), Value::Array(points.collect()));
        table.insert(
            "opacity_unit".into(),
            Value::Float(self.transfer.opacity_unit()),
        );
        table.insert("classification".into(), self.classification.name().into());
        table.insert(
            "classified_format".into(),
            self.classified_format.name().into(),
        );
        table
    }

    fn camera_table(&self) -> Table {
        let camera = &self.camera;
        let mut table = Table::new();
        table.insert("eye".into(), floats(&camera.eye.to_array()));
        table.insert("target".into(), floats(&camera.target.to_array()));
        table.insert("up".into(), floats(&camera.up.to_array()));
        match camera.projection {
            Projection::Perspective { fov_y } => {
                table.insert("projection".into(), "perspective".into());
                table.insert("fov_y".into(), Value::Float(fov_y));
            }
            Projection::Orthographic { height } => {
                table.insert("projection".into(), "orthographic".into());
                table.insert("ortho_height".into(), Value::Float(height));
            }
        }
        table.insert("width".into(), i64::from(camera.width).into());
        table.insert("height".into(), i64::from(camera.height).into());
        table
    }

    fn render_table(&self) -> Table {
        let render = &self.render;
        let given = |key: &str| render.given.contains(&key);
        let mut table = Table::new();
        table.insert("method".into(), render.method.name().into());
        table.insert("compositing".into(), render.compositing.name().into());
        if given("step") {
            match render.sampling {
                Sampling::Step(step) => table.insert("step".into(), Value::Float(step)),
                Sampling::Slices(n) => table.insert("slices".into(), i64::from(n).into()),
            };
        }
        table.insert("background".into(), floats(&render.background));
        if given("framebuffer") {
            table.insert("framebuffer".into(), render.framebuffer.name().into());
        }
        if given("early_termination") {
            table.insert(
                "early_termination".into(),
                Value::Float(render.early_termination),
            );
        }
        if given("empty_space_skipping") {
            table.insert(
                "empty_space_skipping".into(),
                render.empty_space_skipping.into(),
            );
        }
        if given("slice2d_correction") {
            table.insert(
                "slice2d_correction".into(),
                render.slice2d_correction.into(),
            );
        }
        table.insert("jitter".into(), render.jitter.into());
        table.insert("jitter_seed".into(), i64::from(render.jitter_seed).into());
        table.insert("lod".into(), keyword(&render.lod));
        table.insert("lod_scale".into(), Value::Float(render.lod_scale));
        if let Some(tolerance) = render.tolerance {
            table.insert("tolerance".into(), Value::Float(tolerance));
        }
        table
    }
}

fn floats(values: &[f64]) -> Value {
    Value::Array(values.iter().map(|&v| Value::Float(v)).collect())
}

/// A key's value that is a word or a number or a boolean (`"auto"`, or the setting).
fn keyword(value: &impl serde::Serialize) -> Value {
    // A plain string, integer or boolean always serialises.
    Value::try_from(value).unwrap_or_else(|_| Value::String("auto".into()))
}
