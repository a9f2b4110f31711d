//! What the mouse and keys do to the camera and the scene, as ParaView's and VTK's trackball
//! styles do it: a left drag orbits about the target (the drag across the window's height
//! turns 180 degrees), a middle or shift drag pans so the point under the cursor at the
//! target's depth follows it, the wheel dollies towards the target (or shrinks an orthographic
//! view) by 10 % a notch. Pure camera math, tested without a window.

use dvr::camera::{Camera, Projection};
use glam::DQuat;

/// A drag's effect.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Drag {
    Orbit,
    Pan,
}

/// `camera` after the cursor moved by `(dx, dy)` pixels (x right, y down) while dragging.
pub fn dragged(camera: &Camera, drag: Drag, (dx, dy): (f64, f64)) -> Camera {
    let frame = camera.frame();
    let pixels = f64::from(camera.height.max(1));
    match drag {
        Drag::Orbit => {
            let per_pixel = std::f64::consts::PI / pixels;
            // Dragging right turns the scene right: the eye goes left, about the view's up;
            // dragging down tips its top towards the viewer: the eye goes up, about its right.
            let rotation = DQuat::from_axis_angle(frame.up, -dx * per_pixel)
                * DQuat::from_axis_angle(frame.right, -dy * per_pixel);
            let offset = rotation * (camera.eye - camera.target);
            Camera {
                eye: camera.target + offset,
                up: (rotation * frame.up).normalize(),
                ..*camera
            }
        }
        Drag::Pan => {
            let distance = (camera.target - camera.eye).length();
            let view_height = match camera.projection {
                Projection::Perspective { fov_y } => {
                    2.0 * distance * (fov_y.to_radians() / 2.0).tan()
                }
                Projection::Orthographic { height } => height,
            };
            let per_pixel = view_height / pixels;
            let shift = (-dx * frame.right + dy * frame.up) * per_pixel;
            Camera {
                eye: camera.eye + shift,
                target: camera.target + shift,
                ..*camera
            }
        }
    }
}

/// `camera` after `notches` of the wheel (positive: towards the target).
pub fn zoomed(camera: &Camera, notches: f64) -> Camera {
    let factor = 0.9f64.powf(notches.clamp(-50.0, 50.0));
    match camera.projection {
        Projection::Perspective { .. } => {
            let offset = camera.eye - camera.target;
            let distance = offset.length();
            // Never onto the target, never past where f64 keeps the view finite.
            let next = (distance * factor).clamp(1e-6, 1e6);
            Camera {
                eye: camera.target + offset * (next / distance),
                ..*camera
            }
        }
        Projection::Orthographic { height } => Camera {
            projection: Projection::Orthographic {
                height: (height * factor).clamp(1e-6, 1e6),
            },
            ..*camera
        },
    }
}

/// The camera keeps its view at a new window size.
pub fn resized(camera: &Camera, width: u32, height: u32) -> Camera {
    Camera {
        width,
        height,
        ..*camera
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use glam::DVec3;

    /// The angle between two vectors, in degrees.
    fn angle(a: DVec3, b: DVec3) -> f64 {
        a.normalize()
            .dot(b.normalize())
            .clamp(-1.0, 1.0)
            .acos()
            .to_degrees()
    }

    fn camera() -> Camera {
        Camera {
            eye: DVec3::new(0.0, 0.0, 2.5),
            target: DVec3::ZERO,
            up: DVec3::Y,
            projection: Projection::Perspective { fov_y: 30.0 },
            width: 200,
            height: 100,
        }
    }

    #[test]
    fn a_drag_across_the_height_orbits_half_a_turn() {
        let turned = dragged(&camera(), Drag::Orbit, (100.0, 0.0));
        assert!((angle(turned.eye, camera().eye) - 180.0).abs() < 1e-9);
        assert!((turned.eye.length() - 2.5).abs() < 1e-12);
        let quarter = dragged(&camera(), Drag::Orbit, (50.0, 0.0));
        // Dragging right moves the eye to the left (-x): the scene turns right.
        assert!(quarter.eye.x < -2.4, "{:?}", quarter.eye);
        let tipped = dragged(&camera(), Drag::Orbit, (0.0, 50.0));
        assert!(tipped.eye.y > 2.4, "{:?}", tipped.eye);
        assert!((angle(tipped.up, tipped.eye) - 90.0).abs() < 1e-9);
    }

    #[test]
    fn panning_moves_eye_and_target_together_at_the_targets_scale() {
        let c = camera();
        let panned = dragged(&c, Drag::Pan, (10.0, 0.0));
        assert_eq!(panned.eye - c.eye, panned.target - c.target);
        let view_height = 2.0 * 2.5 * 15f64.to_radians().tan();
        assert!((panned.target.x + 10.0 * view_height / 100.0).abs() < 1e-12);
        let ortho = Camera {
            projection: Projection::Orthographic { height: 2.0 },
            ..c
        };
        let panned = dragged(&ortho, Drag::Pan, (0.0, 50.0));
        assert!((panned.target.y - 1.0).abs() < 1e-12);
    }

    #[test]
    fn zooming_dollies_or_shrinks_and_stays_finite() {
        let c = camera();
        let closer = zoomed(&c, 1.0);
        assert!((closer.eye.length() - 2.25).abs() < 1e-12);
        assert!((zoomed(&closer, -1.0).eye.length() - 2.5).abs() < 1e-12);
        let far = (0..1000).fold(c, |c, _| zoomed(&c, -50.0));
        assert!(far.eye.is_finite() && far.eye.length() <= 1e6 * 1.000001);
        let near = (0..1000).fold(c, |c, _| zoomed(&c, 50.0));
        assert!(near.eye.length() >= 1e-6 * 0.999999);
        assert!(near.validate().is_ok());
        let ortho = Camera {
            projection: Projection::Orthographic { height: 2.0 },
            ..c
        };
        assert_eq!(
            zoomed(&ortho, 1.0).projection,
            Projection::Orthographic { height: 1.8 }
        );
    }
}
