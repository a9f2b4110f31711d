//! The look-at camera of docs/MODEL.md §4: ray generation for the CPU reference and the matching Vulkan
//! view-projection for the rasterising renderers. Both put row 0 at the top of the image.

use glam::{DMat4, DVec3, DVec4, Mat4};

use crate::error::{Error, Result};

/// How the camera projects.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Projection {
    /// Vertical field of view in degrees.
    Perspective { fov_y: f64 },
    /// Height of the view in box units.
    Orthographic { height: f64 },
}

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
    /// Checks that the frame is well defined and the projection parameters are sane.
    pub fn validate(&self) -> Result<()> {
        let finite = [self.eye, self.target, self.up]
            .iter()
            .all(|v| v.is_finite());
        if !finite {
            return Err(Error::invalid("camera eye, target and up must be finite"));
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
            Projection::Perspective { fov_y } if !(fov_y > 0.0 && fov_y < 180.0) => Err(
                Error::invalid(format!("camera fov_y {fov_y} must lie in (0, 180) degrees")),
            ),
            Projection::Orthographic { height } if !(height > 0.0 && height.is_finite()) => {
                Err(Error::invalid(format!(
                    "camera ortho_height {height} must be positive and finite"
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

    /// Vulkan clip-space projection of camera coordinates (forward = +z, depth in `[0, 1]`
    /// between `near` and `far`, NDC y pointing down so row 0 is the top, as docs/MODEL.md §4 has it).
    pub fn projection_matrix(&self, near: f64, far: f64) -> DMat4 {
        match self.projection {
            Projection::Perspective { fov_y } => {
                let tan = (fov_y.to_radians() * 0.5).tan();
                let depth_scale = far / (far - near);
                DMat4::from_cols(
                    DVec4::new(1.0 / (tan * self.aspect()), 0.0, 0.0, 0.0),
                    DVec4::new(0.0, -1.0 / tan, 0.0, 0.0),
                    DVec4::new(0.0, 0.0, depth_scale, 1.0),
                    DVec4::new(0.0, 0.0, -near * depth_scale, 0.0),
                )
            }
            Projection::Orthographic { height } => {
                let half_h = height * 0.5;
                DMat4::from_cols(
                    DVec4::new(1.0 / (half_h * self.aspect()), 0.0, 0.0, 0.0),
                    DVec4::new(0.0, -1.0 / half_h, 0.0, 0.0),
                    DVec4::new(0.0, 0.0, 1.0 / (far - near), 0.0),
                    DVec4::new(0.0, 0.0, -near / (far - near), 1.0),
                )
            }
        }
    }

    /// Near and far depths that enclose a box of half-extent `half` from this camera: the near
    /// plane sits just in front of the eye so a camera inside the box still sees it.
    pub fn depth_range(&self, half: DVec3) -> (f64, f64) {
        let forward = self.frame().forward;
        let far = box_corners(half)
            .iter()
            .map(|c| (*c - self.eye).dot(forward))
            .fold(0.0f64, f64::max);
        // Nothing depth-tests, so a generous far plane costs nothing; a tight one (1% beyond the
        // farthest corner) was seen to clip the last slices near that corner on lavapipe.
        let far = far.max(1e-3) * 2.0 + 1e-3;
        let near = if self.is_orthographic() {
            0.0
        } else {
            far * 1e-6
        };
        (near, far)
    }

    /// The single-precision clip-from-world matrix the GPU uses, for a box of half-extent `half`.
    pub fn clip_from_world(&self, half: DVec3) -> Mat4 {
        let (near, far) = self.depth_range(half);
        (self.projection_matrix(near, far) * self.view_matrix()).as_mat4()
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
