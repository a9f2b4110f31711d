//! A host's view of the volume: its view and projection matrices and the model matrix that
//! places the volume's box in its world (docs/EMBEDDING.md), and the box-space rays they
//! define, which is what every renderer marches.
//!
//! Nothing here assumes a handedness, a depth range or a depth direction: the pixel rays are
//! read off the clip-from-box matrix itself. The ray through normalised device coordinates
//! `(x, y)` is the line where clip `x - x w = 0` and `y - y w = 0`, which in box space is the
//! intersection of two planes; its direction, the cross product of their normals, is affine
//! in `(x, y)`. A perspective view's rays meet at the eye (where clip `x = y = w = 0`);
//! an orthographic view's rays are parallel and start on its near plane (clip `z = 0`, or
//! `z = w` reversed), which for a scene camera is the image plane through the eye.
//! Opacity units stay in box units whatever the model matrix's scale, because the rays are
//! box-space lines.

use glam::{DMat3, DMat4, DVec3, DVec4, Mat4};

use crate::camera::{Camera, Frame, Projection, Ray};
use crate::error::{Error, Result};

/// The near plane of the perspective projection a [`Camera`] becomes, in box units (the box is
/// 1 across): reversed-Z with an infinite far plane keeps depth precise from there on.
pub const CAMERA_NEAR: f64 = 1e-3;

/// How the host's depth buffer orders depths.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum DepthDirection {
    /// Depth 0 at the near plane, 1 at the far one (the default of Vulkan's conventions).
    #[default]
    Standard,
    /// Depth 1 at the near plane, 0 at the far one (or at infinity): better float precision.
    Reversed,
}

/// The host's matrices for one frame.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct View {
    /// World to view (eye) space.
    pub view: DMat4,
    /// View space to Vulkan clip space (NDC `y` down, depth in `[0, 1]`), perspective or
    /// orthographic, finite or infinite far plane.
    pub projection: DMat4,
    /// The volume's box (docs/MODEL.md §1, `[-h, h]`) to world space.
    pub model: DMat4,
    /// Which way the projection orders depth.
    pub depth: DepthDirection,
}

impl View {
    /// The matrices of a scene camera (docs/MODEL.md §4), with the box as the world: a
    /// reversed-Z projection, perspective with an infinite far plane beyond [`CAMERA_NEAR`], or
    /// orthographic from the eye plane to `reach` box units ahead.
    pub fn of_camera(camera: &Camera, reach: f64) -> Self {
        let aspect = camera.aspect();
        let projection = match camera.projection {
            Projection::Perspective { fov_y } => {
                let tan = (fov_y.to_radians() * 0.5).tan();
                // Camera space has +z forward: clip w = z, depth = near / z.
                DMat4::from_cols(
                    DVec4::new(1.0 / (tan * aspect), 0.0, 0.0, 0.0),
                    DVec4::new(0.0, -1.0 / tan, 0.0, 0.0),
                    DVec4::new(0.0, 0.0, 0.0, 1.0),
                    DVec4::new(0.0, 0.0, CAMERA_NEAR, 0.0),
                )
            }
            Projection::Orthographic { height } => {
                let half_h = height * 0.5;
                let far = reach.max(1e-3);
                // depth = 1 - z / far over [0, far].
                DMat4::from_cols(
                    DVec4::new(1.0 / (half_h * aspect), 0.0, 0.0, 0.0),
                    DVec4::new(0.0, -1.0 / half_h, 0.0, 0.0),
                    DVec4::new(0.0, 0.0, -1.0 / far, 0.0),
                    DVec4::new(0.0, 0.0, 1.0, 1.0),
                )
            }
        };
        Self {
            view: camera.view_matrix(),
            projection,
            model: DMat4::IDENTITY,
            depth: DepthDirection::Reversed,
        }
    }

    /// This view for a host that draws with a negative viewport height (`y = height, height =
    /// -height`: the common Vulkan y-flip, for a y-up projection such as OpenGL's). The
    /// renderers set a standard viewport, and a flipped viewport is a standard one with clip
    /// `y` negated: so the projection's `y` row is negated here, and the volume lands on the
    /// pixels the host's geometry does, at the same depth. Without it the volume is drawn
    /// mirrored against the host's scene: the library cannot see the host's viewport to warn.
    pub fn for_flipped_viewport(self) -> Self {
        let flip = DMat4::from_diagonal(DVec4::new(1.0, -1.0, 1.0, 1.0));
        Self {
            projection: flip * self.projection,
            ..self
        }
    }

    /// Clip space from box space: `projection * view * model`.
    pub fn clip_from_box(&self) -> DMat4 {
        self.projection * self.view * self.model
    }

    /// The single-precision matrix the GPU uses.
    pub fn clip_from_box_f32(&self) -> Mat4 {
        self.clip_from_box().as_mat4()
    }

    /// The box-space rays of a `width x height` image of this view.
    pub fn rays(&self, width: u32, height: u32) -> Result<ViewRays> {
        ViewRays::new(self, width, height)
    }
}

/// The box-space ray of every pixel of one view: pixel `(px, py)` (row 0 at the top) has
/// `x = 2 (px + 0.5) / W - 1`, `y = 1 - 2 (py + 0.5) / H`, and
/// - perspective: origin `eye`, direction `normalize(forward + x right + y up)`;
/// - orthographic: origin `eye + x right + y up` on the near plane, direction `forward`
///   (unit).
///
/// For a [`Camera`] this is docs/MODEL.md §4 exactly: `right` and `up` are its frame scaled by
/// the view's half-extents.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ViewRays {
    pub perspective: bool,
    pub eye: DVec3,
    pub forward: DVec3,
    pub right: DVec3,
    pub up: DVec3,
    /// The unit normal of the plane orthographic rays start on (through `eye`; never
    /// perpendicular to `forward`); the axis for perspective views.
    pub start_normal: DVec3,
    pub width: u32,
    pub height: u32,
}

impl ViewRays {
    fn new(view: &View, width: u32, height: u32) -> Result<Self> {
        let clip = view.clip_from_box();
        if !clip.is_finite() || !view.view.is_finite() || !view.model.is_finite() {
            return Err(Error::invalid("the view's matrices must be finite"));
        }
        if width == 0 || height == 0 {
            return Err(Error::invalid("a view needs a non-empty image"));
        }
        let row = |i: usize| clip.row(i);
        let [r0, r1, r2, r3] = [row(0), row(1), row(2), row(3)];
        let xyz = |r: DVec4| r.truncate();
        let scale = [r0, r1, r2, r3]
            .iter()
            .map(|r| xyz(*r).length())
            .fold(0.0, f64::max);
        let singular = || Error::invalid("the view's clip-from-box matrix is singular");
        if scale <= 0.0 {
            return Err(singular());
        }
        let perspective = xyz(r3).length() > 1e-9 * scale;
        // Direction through NDC (x, y_vk): cross of the planes (r0 - x r3) and (r1 - y_vk r3);
        // with y = -y_vk it is a0 x a1 - x (a3 x a1) + y (a0 x a3).
        let (a0, a1, a2, a3) = (xyz(r0), xyz(r1), xyz(r2), xyz(r3));
        let mut forward = a0.cross(a1);
        let mut right = -a3.cross(a1);
        let mut up = a0.cross(a3);
        let ahead = if perspective {
            forward.dot(a3)
        } else {
            match view.depth {
                DepthDirection::Standard => forward.dot(a2),
                DepthDirection::Reversed => -forward.dot(a2),
            }
        };
        if ahead == 0.0 || !ahead.is_finite() || forward.length() == 0.0 {
            return Err(singular());
        }
        if ahead < 0.0 {
            forward = -forward;
            right = -right;
            up = -up;
        }
        let solve = |rows: [DVec4; 3]| -> Result<DVec3> {
            let m = DMat3::from_cols(xyz(rows[0]), xyz(rows[1]), xyz(rows[2])).transpose();
            let det = m.determinant();
            if det.abs() < 1e-300 || !det.is_finite() {
                return Err(singular());
            }
            Ok(m.inverse() * -DVec3::new(rows[0].w, rows[1].w, rows[2].w))
        };
        if perspective {
            let eye = solve([r0, r1, r3])?;
            return Ok(Self {
                perspective,
                eye,
                forward,
                right,
                up,
                start_normal: forward.normalize(),
                width,
                height,
            });
        }
        // Orthographic: rays start on the near plane (`ahead` above keeps it from being
        // parallel to them).
        let near = match view.depth {
            DepthDirection::Standard => r2,
            DepthDirection::Reversed => r2 - r3,
        };
        let origin = |x: f64, y: f64| solve([r0 - x * r3, r1 + y * r3, near]);
        let centre = origin(0.0, 0.0)?;
        let normal = xyz(near).normalize();
        Ok(Self {
            perspective,
            eye: centre,
            forward: forward.normalize(),
            right: origin(1.0, 0.0)? - centre,
            up: origin(0.0, 1.0)? - centre,
            start_normal: if normal.dot(forward) < 0.0 {
                -normal
            } else {
                normal
            },
            width,
            height,
        })
    }

    /// The ray through the centre of pixel `(px, py)`.
    pub fn ray(&self, px: u32, py: u32) -> Ray {
        let x = 2.0 * (f64::from(px) + 0.5) / f64::from(self.width) - 1.0;
        let y = 1.0 - 2.0 * (f64::from(py) + 0.5) / f64::from(self.height);
        let offset = x * self.right + y * self.up;
        if self.perspective {
            Ray {
                origin: self.eye,
                direction: (self.forward + offset).normalize(),
            }
        } else {
            Ray {
                origin: self.eye + offset,
                direction: self.forward,
            }
        }
    }

    /// The unit direction of the central ray: the axis slices are perpendicular to.
    pub fn axis(&self) -> DVec3 {
        self.forward.normalize()
    }

    /// The smallest `|cos|` between a ray of the view and unit `axis`: a corner ray's
    /// (perspective; the view's rays span the rectangle of its corners), or the one direction
    /// of orthographic rays.
    pub fn smallest_cosine(&self, axis: DVec3) -> f64 {
        if !self.perspective {
            return self.forward.normalize().dot(axis).abs();
        }
        [(-1.0, -1.0), (1.0, -1.0), (-1.0, 1.0), (1.0, 1.0)]
            .map(|(x, y)| (self.forward + x * self.right + y * self.up).normalize())
            .iter()
            .map(|d| d.dot(axis).abs())
            .fold(1.0f64, f64::min)
    }

    /// The largest extent of one pixel on a plane `distance` ahead along the axis.
    pub fn pixel_footprint(&self, distance: f64) -> f64 {
        let per_pixel = (2.0 * self.right.length() / f64::from(self.width))
            .max(2.0 * self.up.length() / f64::from(self.height));
        if self.perspective {
            per_pixel * distance.max(0.0) / self.forward.length()
        } else {
            per_pixel
        }
    }
}

impl Camera {
    /// The camera's frame as [`ViewRays`] (docs/MODEL.md §4), without going through matrices.
    pub fn view_rays(&self) -> ViewRays {
        let Frame { right, up, forward } = self.frame();
        let (perspective, half_height) = match self.projection {
            Projection::Perspective { fov_y } => (true, (fov_y.to_radians() * 0.5).tan()),
            Projection::Orthographic { height } => (false, height * 0.5),
        };
        let half_width = half_height * self.aspect();
        ViewRays {
            perspective,
            eye: self.eye,
            forward,
            right: right * half_width,
            up: up * half_height,
            start_normal: forward,
            width: self.width,
            height: self.height,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn camera(projection: Projection, width: u32, height: u32) -> Camera {
        Camera {
            eye: DVec3::new(1.3, 0.7, 2.1),
            target: DVec3::new(0.1, -0.05, 0.0),
            up: DVec3::Y,
            projection,
            width,
            height,
        }
    }

    fn assert_same_rays(a: &ViewRays, b: &Camera) {
        for (px, py) in [
            (0, 0),
            (b.width - 1, 0),
            (3, b.height - 1),
            (b.width / 2, 5),
        ] {
            let (ra, rb) = (a.ray(px, py), b.ray(px, py));
            assert!(
                ra.direction.abs_diff_eq(rb.direction, 1e-12),
                "{ra:?} vs {rb:?}"
            );
            // Origins may differ along the ray only for perspective (both are the eye).
            assert!(ra.origin.abs_diff_eq(rb.origin, 1e-12), "{ra:?} vs {rb:?}");
        }
    }

    #[test]
    fn a_cameras_matrices_give_its_rays() -> Result<()> {
        for projection in [
            Projection::Perspective { fov_y: 35.0 },
            Projection::Orthographic { height: 1.3 },
        ] {
            let cam = camera(projection, 40, 24);
            let view = View::of_camera(&cam, 6.0);
            assert_same_rays(&view.rays(40, 24)?, &cam);
            assert_same_rays(&cam.view_rays(), &cam);
        }
        Ok(())
    }

    #[test]
    fn right_handed_standard_and_reversed_hosts_agree_with_the_camera() -> Result<()> {
        // A typical engine: right-handed look-at (-z forward), glam's Vulkan projections.
        use glam::dcamera::rh::{proj::vulkan, view::look_at_mat4};
        let cam = camera(Projection::Perspective { fov_y: 50.0 }, 32, 32);
        let view = look_at_mat4(cam.eye, cam.target, cam.up);
        let fov = 50f64.to_radians();
        let standard = vulkan::perspective(fov, 1.0, 0.01, 100.0);
        let reversed = vulkan::perspective_infinite_reverse(fov, 1.0, 0.01);
        for (projection, depth) in [
            (standard, DepthDirection::Standard),
            (reversed, DepthDirection::Reversed),
        ] {
            let host = View {
                view,
                projection,
                model: DMat4::IDENTITY,
                depth,
            };
            assert_same_rays(&host.rays(32, 32)?, &cam);
        }
        Ok(())
    }

    #[test]
    fn orthographic_rays_start_on_the_hosts_near_plane() -> Result<()> {
        // A right-handed host with its near plane 10 behind the eye: what lies between that
        // plane and the eye is seen too, so rays start there.
        use glam::dcamera::rh::{proj::vulkan, view::look_at_mat4};
        let (eye, target) = (DVec3::new(0.3, 0.2, 2.0), DVec3::ZERO);
        let forward = (target - eye).normalize();
        let view = View {
            view: look_at_mat4(eye, target, DVec3::Y),
            projection: vulkan::orthographic(-0.8, 0.8, -0.6, 0.6, -10.0, 10.0),
            model: DMat4::IDENTITY,
            depth: DepthDirection::Standard,
        };
        let rays = view.rays(16, 12)?;
        assert!(!rays.perspective);
        assert!(rays.forward.abs_diff_eq(forward, 1e-12));
        assert!(
            rays.eye.abs_diff_eq(eye - 10.0 * forward, 1e-9),
            "{:?}",
            rays.eye
        );
        assert!(rays.start_normal.abs_diff_eq(forward, 1e-12));
        // Corner rays are offset across the view's half-width and half-height.
        let ray = rays.ray(15, 0);
        let offset = ray.origin - rays.eye;
        assert!(offset.dot(forward).abs() < 1e-9);
        assert!(
            (offset.length() - (0.75f64.hypot(0.55))).abs() < 1e-9,
            "{offset:?}"
        );
        Ok(())
    }

    #[test]
    fn the_model_matrix_moves_the_box_not_the_opacity_unit() -> Result<()> {
        // The box scaled by 3 and moved: its rays are the camera's, seen from the box.
        let cam = camera(Projection::Perspective { fov_y: 40.0 }, 16, 16);
        let model = DMat4::from_translation(DVec3::new(5.0, -2.0, 1.0))
            * DMat4::from_scale(DVec3::splat(3.0));
        let world = View::of_camera(&cam, 10.0);
        let host = View { model, ..world };
        let rays = host.rays(16, 16)?;
        let box_eye = model.inverse().transform_point3(cam.eye);
        assert!(rays.eye.abs_diff_eq(box_eye, 1e-12));
        let ray = rays.ray(3, 9);
        let world_dir = cam.ray(3, 9).direction;
        let box_dir = model.inverse().transform_vector3(world_dir).normalize();
        assert!(ray.direction.abs_diff_eq(box_dir, 1e-12));
        Ok(())
    }

    #[test]
    fn degenerate_views_are_errors() {
        let cam = camera(Projection::Perspective { fov_y: 40.0 }, 16, 16);
        let zero = View {
            projection: DMat4::ZERO,
            ..View::of_camera(&cam, 1.0)
        };
        assert!(zero.rays(16, 16).is_err());
        let nan = View {
            model: DMat4::from_scale(DVec3::splat(f64::NAN)),
            ..View::of_camera(&cam, 1.0)
        };
        assert!(nan.rays(16, 16).is_err());
    }
}
