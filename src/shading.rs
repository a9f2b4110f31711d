//! Blinn-Phong shading of SPEC §5, shared by the CPU reference and (as GLSL in
//! `shaders/common/shading.glsl`) the GPU renderers.

use glam::DVec3;

use crate::scene::Shading;
use crate::volume::Volume;

/// Gradients below this magnitude leave the sample unshaded (SPEC §5).
pub const MIN_GRADIENT: f64 = 1e-6;

/// The coefficients and light of SPEC §5.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ShadingModel {
    pub ambient: f64,
    pub diffuse: f64,
    pub specular: f64,
    pub shininess: f64,
    /// Unit direction towards the light; `None` is a headlight (towards the eye).
    pub towards_light: Option<DVec3>,
}

impl From<&Shading> for ShadingModel {
    fn from(s: &Shading) -> Self {
        Self {
            ambient: s.ambient,
            diffuse: s.diffuse,
            specular: s.specular,
            shininess: s.shininess,
            // `light_dir` points from the light into the scene (docs/MODEL.md §5).
            towards_light: s.light_dir.map(|d| -DVec3::from_array(d).normalize()),
        }
    }
}

impl ShadingModel {
    /// `c' = c (ka + kd |n.l|) + ks |n.h|^p`, two-sided, with `v` towards the eye; `c` as is
    /// where the gradient is too small to define `n`.
    pub fn shade(&self, colour: DVec3, gradient: DVec3, towards_eye: DVec3) -> DVec3 {
        let magnitude = gradient.length();
        if magnitude < MIN_GRADIENT {
            return colour;
        }
        let n = -gradient / magnitude;
        let l = self.towards_light.unwrap_or(towards_eye);
        let h = (l + towards_eye).normalize_or_zero();
        let diffuse = n.dot(l).abs();
        let specular = n.dot(h).abs().powf(self.shininess);
        colour * (self.ambient + self.diffuse * diffuse) + DVec3::splat(self.specular * specular)
    }
}

/// SPEC §5's gradient of `s` at texture coordinate `t`: central differences one voxel either
/// side in texture space, divided by the physical distance between them.
pub fn gradient(volume: &Volume, t: DVec3) -> DVec3 {
    let dims = volume.dims();
    let spacing = volume.spacing();
    let axis = |a: usize| {
        let mut offset = DVec3::ZERO;
        offset[a] = 1.0 / f64::from(dims[a]);
        (volume.sample(t + offset) - volume.sample(t - offset)) / (2.0 * spacing[a])
    };
    DVec3::new(axis(0), axis(1), axis(2))
}

/// SPEC §6's directional light with shadows.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ShadowLight {
    /// Unit direction from the light into the scene.
    pub light_dir: DVec3,
    pub color: DVec3,
    /// The unshadowed share.
    pub ambient: f64,
}

impl ShadowLight {
    /// From the scene's `[shadow]` table; `None` for a zero direction.
    pub fn from_scene(shadow: &crate::scene::Shadow) -> Option<Self> {
        let dir = DVec3::from_array(shadow.light_dir);
        (dir.length() > 0.0).then(|| Self {
            light_dir: dir.normalize(),
            color: DVec3::from_array(shadow.light_color),
            ambient: shadow.ambient,
        })
    }

    /// SPEC §6's colour of a sample whose colour is `colour` and that the light reaches as
    /// `arriving` (the light colour times the transmittance towards the light): with shading,
    /// the diffuse and specular terms are lit by `arriving` and `l = -light_dir`; a sample
    /// without a gradient gets `c (ambient + arriving)`, as without shading.
    pub fn light(
        &self,
        colour: DVec3,
        arriving: DVec3,
        shading: Option<(&ShadingModel, DVec3, DVec3)>,
    ) -> DVec3 {
        let unshaded = colour * (DVec3::splat(self.ambient) + arriving);
        let Some((model, gradient, towards_eye)) = shading else {
            return unshaded;
        };
        let magnitude = gradient.length();
        if magnitude < MIN_GRADIENT {
            return unshaded;
        }
        let n = -gradient / magnitude;
        let l = -self.light_dir;
        let h = (l + towards_eye).normalize_or_zero();
        let diffuse = model.diffuse * n.dot(l).abs();
        let specular = model.specular * n.dot(h).abs().powf(model.shininess);
        colour * (DVec3::splat(model.ambient) + diffuse * arriving) + specular * arriving
    }
}
