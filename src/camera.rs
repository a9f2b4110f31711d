//! The look-at camera of docs/MODEL.md §4: ray generation for the CPU reference, and the view
//! matrix that `view::View::of_camera` makes the renderers' matrices from. Row 0 is at the top
//! of the image.

use glam::{DMat4, DQuat, DVec3, DVec4};

use crate::error::{Error, Result};

/// How the camera projects.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Projection {
    /// Vertical field of view in degrees.
    Perspective { fov_y: f64 },
    /// Height of the view in box units.
    Orthographic { height: f64 },
}

/// How far from the volume's centre the eye and target may be, in box units.
pub const MAX_CAMERA_DISTANCE: f64 = 1e9;
/// The narrowest perspective view, in degrees: below it the f32 projection (`1 / tan`) of
/// the GPU methods no longer resolves the image's pixels (1e-5° renders wrong).
pub const MIN_FOV_Y: f64 = 1e-4;
/// The narrowest orthographic view, in box units.
pub const MIN_ORTHO_HEIGHT: f64 = 1e-6;

/// A look-at camera and the image size it renders.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Camera {
    pub eye: DVec3,
    pub target: DVec3,
    pub up: DVec3,
    pub projection: Projection,
    pub width: u32,
    pub height: u32,
}

/// A ray: `origin + t * direction`, `direction` of unit length.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Ray {
    pub origin: DVec3,
    pub direction: DVec3,
}

/// The camera's orthonormal frame `(r, u, f)`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Frame {
    pub right: DVec3,
    pub up: DVec3,
    pub forward: DVec3,
}

impl Camera {
    /// The camera turned by `degrees` about its up vector through its target: the eye moves,
    /// the target and up stay (`--azimuth`, `dvr bench --orbit`).
    pub fn orbited(&self, degrees: f64) -> Camera {
        let axis = self.up.try_normalize().unwrap_or(DVec3::Y);
        let rotation = DQuat::from_axis_angle(axis, degrees.to_radians());
        Camera {
            eye: self.target + rotation * (self.eye - self.target),
            ..*self
        }
    }

    /// Checks that the frame is well defined and the projection parameters are sane.
    pub fn validate(&self) -> Result<()> {
        let finite = [self.eye, self.target, self.up]
            .iter()
            .all(|v| v.is_finite());
        if !finite {
            return Err(Error::invalid("camera eye, target and up must be finite"));
        }
        // Beyond this, f64 positions along a ray to the box lose the box's scale (rays from
        // 1e200 meet it at a distance whose last bit is 1e184), and f32 matrices the view.
        if [self.eye, self.target]
            .iter()
            .any(|v| v.abs().max_element() > MAX_CAMERA_DISTANCE)
        {
            return Err(Error::invalid(format!(
                "camera eye and target must lie within {MAX_CAMERA_DISTANCE:e} box units of the volume's centre"
            )));
        }
        if (self.target - self.eye).length() < 1e-12 {
            return Err(Error::invalid("camera eye and target coincide"));
        }
        if (self.target - self.eye).cross(self.up).length() < 1e-12 {
            return Err(Error::invalid(
                "camera up is parallel to the view direction",
            ));
        }
        match self.projection {
            Projection::Perspective { fov_y } if !(MIN_FOV_Y..180.0).contains(&fov_y) => {
                Err(Error::invalid(format!(
                    "camera fov_y {} must lie in [{MIN_FOV_Y:e}, 180) degrees (narrower views lose the f32 projection's precision)",
                    crate::error::Short(fov_y)
                )))
            }
            Projection::Orthographic { height }
                if !(MIN_ORTHO_HEIGHT..=MAX_CAMERA_DISTANCE).contains(&height) =>
            {
                Err(Error::invalid(format!(
                    "camera ortho_height {height} must lie in [{MIN_ORTHO_HEIGHT:e}, {MAX_CAMERA_DISTANCE:e}] box units"
                )))
            }
            _ if self.width == 0 || self.height == 0 => Err(Error::invalid(format!(
                "image size {}x{} must not be zero",
                self.width, self.height
            ))),
            _ => Ok(()),
        }
    }

    /// `f = normalize(target - eye)`, `r = normalize(f x up)`, `u = r x f`.
    pub fn frame(&self) -> Frame {
        let forward = (self.target - self.eye).normalize();
        let right = forward.cross(self.up).normalize();
        Frame {
            right,
            up: right.cross(forward),
            forward,
        }
    }

    pub fn aspect(&self) -> f64 {
        f64::from(self.width) / f64::from(self.height)
    }

    pub fn is_orthographic(&self) -> bool {
        matches!(self.projection, Projection::Orthographic { .. })
    }

    /// The ray through the centre of pixel `(px, py)`, exactly as docs/MODEL.md §4 writes it.
    pub fn ray(&self, px: u32, py: u32) -> Ray {
        let frame = self.frame();
        let ndc_x = 2.0 * (f64::from(px) + 0.5) / f64::from(self.width) - 1.0;
        let ndc_y = 1.0 - 2.0 * (f64::from(py) + 0.5) / f64::from(self.height);
        match self.projection {
            Projection::Perspective { fov_y } => {
                let tan = (fov_y.to_radians() * 0.5).tan();
                let x = ndc_x * tan * self.aspect();
                let y = ndc_y * tan;
                Ray {
                    origin: self.eye,
                    direction: (frame.forward + x * frame.right + y * frame.up).normalize(),
                }
            }
            Projection::Orthographic { height } => {
                let x = ndc_x * height * 0.5 * self.aspect();
                let y = ndc_y * height * 0.5;
                Ray {
                    origin: self.eye + x * frame.right + y * frame.up,
                    direction: frame.forward,
                }
            }
        }
    }

    /// View matrix: world to camera coordinates `(dot(p-eye, r), dot(p-eye, u), dot(p-eye, f))`.
    pub fn view_matrix(&self) -> DMat4 {
        let Frame { right, up, forward } = self.frame();
        let e = self.eye;
        DMat4::from_cols(
            DVec4::new(right.x, up.x, forward.x, 0.0),
            DVec4::new(right.y, up.y, forward.y, 0.0),
            DVec4::new(right.z, up.z, forward.z, 0.0),
            DVec4::new(-right.dot(e), -up.dot(e), -forward.dot(e), 1.0),
        )
    }
}

/// The eight corners of the box `[-half, half]`; corner `i` has `+half` on axis `a` where bit `a` of `i` is set.
pub fn box_corners(half: DVec3) -> [DVec3; 8] {
    std::array::from_fn(|i| {
        DVec3::new(
            if i & 1 != 0 { half.x } else { -half.x },
            if i & 2 != 0 { half.y } else { -half.y },
            if i & 4 != 0 { half.z } else { -half.z },
        )
    })
}

/// Where `ray` is inside the box `[-half, half]`: `(t_enter, t_exit)` with `t_enter` clamped
/// at 0 (a camera inside the box integrates from the eye); `None` if it misses.
pub fn intersect_box(ray: &Ray, half: DVec3) -> Option<(f64, f64)> {
    let mut t0 = 0.0f64;
    let mut t1 = f64::INFINITY;
    for axis in 0..3 {
        let o = ray.origin[axis];
        let d = ray.direction[axis];
        let h = half[axis];
        if d.abs() < 1e-300 {
            if o < -h || o > h {
                return None;
            }
            continue;
        }
        let (a, b) = ((-h - o) / d, (h - o) / d);
        t0 = t0.max(a.min(b));
        t1 = t1.min(a.max(b));
    }
    (t0 < t1).then_some((t0, t1))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn camera(projection: Projection, up: DVec3) -> Camera {
        Camera {
            eye: DVec3::new(0.0, 0.0, 2.0),
            target: DVec3::ZERO,
            up,
            projection,
            width: 4,
            height: 2,
        }
    }

    #[test]
    fn rays_by_hand_on_a_non_square_image() {
        // f = -z, r = +x, u = +y; pixel (0, 0) of 4x2 sits at NDC (-0.75, 0.5).
        let persp = camera(Projection::Perspective { fov_y: 90.0 }, DVec3::Y);
        let frame = persp.frame();
        assert!(frame.forward.abs_diff_eq(-DVec3::Z, 1e-15));
        assert!(frame.right.abs_diff_eq(DVec3::X, 1e-15));
        assert!(frame.up.abs_diff_eq(DVec3::Y, 1e-15));
        // tan(45 deg) = 1 and aspect 2: x = -0.75 * 2, y = 0.5.
        let ray = persp.ray(0, 0);
        assert_eq!(ray.origin, persp.eye);
        let expected = DVec3::new(-1.5, 0.5, -1.0) / 3.5f64.sqrt();
        assert!(ray.direction.abs_diff_eq(expected, 1e-15), "{ray:?}");
        // The last pixel mirrors it.
        let last = persp.ray(3, 1);
        let mirrored = DVec3::new(1.5, -0.5, -1.0) / 3.5f64.sqrt();
        assert!(last.direction.abs_diff_eq(mirrored, 1e-15));
        // Orthographic, height 2: origins spread over the image plane, one direction.
        let ortho = camera(Projection::Orthographic { height: 2.0 }, DVec3::Y);
        let ray = ortho.ray(0, 0);
        assert!(ray.origin.abs_diff_eq(DVec3::new(-1.5, 0.5, 2.0), 1e-15));
        assert!(ray.direction.abs_diff_eq(-DVec3::Z, 1e-15));
    }

    #[test]
    fn an_up_vector_near_the_view_direction_still_gives_an_orthonormal_frame() {
        let near = camera(
            Projection::Perspective { fov_y: 30.0 },
            DVec3::new(0.0, 1e-6, -1.0),
        );
        near.validate().expect("nearly parallel is still a frame");
        let Frame { right, up, forward } = near.frame();
        assert!(right.abs_diff_eq(DVec3::X, 1e-9) && up.abs_diff_eq(DVec3::Y, 1e-9));
        for (a, b) in [(right, up), (up, forward), (forward, right)] {
            assert!(a.dot(b).abs() < 1e-12);
        }
        let parallel = camera(Projection::Perspective { fov_y: 30.0 }, -DVec3::Z);
        assert!(parallel.validate().is_err());
    }

    #[test]
    fn the_cameras_clip_matrix_puts_each_ray_on_its_pixel() {
        for projection in [
            Projection::Perspective { fov_y: 40.0 },
            Projection::Orthographic { height: 1.5 },
        ] {
            let cam = Camera {
                eye: DVec3::new(1.2, 0.6, 1.9),
                target: DVec3::new(0.1, 0.0, -0.1),
                up: DVec3::Y,
                projection,
                width: 7,
                height: 5,
            };
            let clip = crate::view::View::of_camera(&cam, 10.0).clip_from_box();
            for (px, py) in [(0, 0), (6, 4), (3, 1)] {
                let ray = cam.ray(px, py);
                let p = ray.origin + 1.7 * ray.direction;
                let c = clip * p.extend(1.0);
                let ndc = (c.x / c.w, c.y / c.w);
                // Vulkan NDC: y down, so row 0 is at the top as in docs/MODEL.md §4.
                let expected = (
                    2.0 * (f64::from(px) + 0.5) / 7.0 - 1.0,
                    2.0 * (f64::from(py) + 0.5) / 5.0 - 1.0,
                );
                assert!((ndc.0 - expected.0).abs() < 1e-5, "{projection:?} {ndc:?}");
                assert!((ndc.1 - expected.1).abs() < 1e-5, "{projection:?} {ndc:?}");
                assert!(c.z / c.w >= 0.0 && c.z / c.w <= 1.0);
            }
        }
    }
}
