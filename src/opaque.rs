//! Opaque geometry (docs/MODEL.md §9): planar convex quadrilaterals in box space, unlit and
//! fully opaque, standing for a host engine's opaque scene. The CPU reference intersects them
//! with each ray; `dvr render` rasterises them with a depth buffer, as a host would.

use glam::DVec3;

use crate::camera::Ray;

/// Corners may stray from their plane by this much, relative to the quad's size: decimal
/// scene files cannot write most planes exactly.
const PLANARITY: f64 = 1e-6;

/// A planar convex quad with its colour.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct OpaqueQuad {
    /// In order around the quad.
    pub corners: [DVec3; 4],
    pub color: [f64; 3],
}

impl OpaqueQuad {
    /// Checks that the corners are finite and make a non-degenerate, planar, convex quad, and
    /// the colour is finite and not negative; the error says which fails.
    pub fn new(corners: [DVec3; 4], color: [f64; 3]) -> Result<Self, String> {
        if !corners.iter().all(|c| c.is_finite()) {
            return Err("corners must be finite".to_owned());
        }
        let most = crate::transfer::MAX_COLOUR;
        if !color.iter().all(|c| (0.0..=most).contains(c)) {
            return Err(format!("color {color:?} must lie in [0, {most:e}]"));
        }
        let quad = Self { corners, color };
        let size = (0..4)
            .map(|i| (corners[(i + 1) % 4] - corners[i]).length())
            .fold(0.0, f64::max);
        let turn = |i: usize| {
            let a = corners[(i + 1) % 4] - corners[i];
            let b = corners[(i + 2) % 4] - corners[(i + 1) % 4];
            a.cross(b)
        };
        // The largest turn's normal: well defined for any quad that spans an area, even one
        // whose edges cross (whose signed area may vanish).
        let normal = (0..4)
            .map(turn)
            .max_by(|a, b| a.length().total_cmp(&b.length()))
            .unwrap_or(DVec3::ZERO);
        if size == 0.0 || normal.length() <= 1e-12 * size * size {
            return Err("the quad is degenerate (its corners do not span an area)".to_owned());
        }
        let n = normal.normalize();
        let centre = corners.iter().copied().sum::<DVec3>() / 4.0;
        if corners
            .iter()
            .any(|c| (*c - centre).dot(n).abs() > PLANARITY * size)
        {
            return Err("the corners are not planar".to_owned());
        }
        let turns_left = (0..4).all(|i| turn(i).dot(n) > 1e-12 * size * size);
        if !turns_left {
            return Err(
                "the quad is not convex (or its corners are not in order around it)".to_owned(),
            );
        }
        Ok(quad)
    }

    /// Twice the area times the unit normal (Newell's method), oriented by the corners' order.
    fn area_normal(&self) -> DVec3 {
        (0..4)
            .map(|i| self.corners[i].cross(self.corners[(i + 1) % 4]))
            .sum()
    }

    /// Where `ray` meets the quad, `t > 0`; `None` if it misses (or runs in its plane).
    pub fn intersect(&self, ray: &Ray) -> Option<f64> {
        let n = self.area_normal();
        let denom = n.dot(ray.direction);
        if denom == 0.0 {
            return None;
        }
        let t = n.dot(self.corners[0] - ray.origin) / denom;
        if !(t > 0.0 && t.is_finite()) {
            return None;
        }
        let p = ray.origin + t * ray.direction;
        let inside = (0..4).all(|i| {
            let edge = self.corners[(i + 1) % 4] - self.corners[i];
            edge.cross(p - self.corners[i]).dot(n) >= 0.0
        });
        inside.then_some(t)
    }
}

/// The nearest quad `ray` meets: its distance and colour.
pub fn nearest_hit(quads: &[OpaqueQuad], ray: &Ray) -> Option<(f64, DVec3)> {
    quads
        .iter()
        .filter_map(|q| q.intersect(ray).map(|t| (t, DVec3::from_array(q.color))))
        .min_by(|a, b| a.0.total_cmp(&b.0))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn square(z: f64) -> [DVec3; 4] {
        [
            DVec3::new(-1.0, -1.0, z),
            DVec3::new(1.0, -1.0, z),
            DVec3::new(1.0, 1.0, z),
            DVec3::new(-1.0, 1.0, z),
        ]
    }

    #[test]
    fn rays_hit_the_nearest_quad_in_front() {
        let near = OpaqueQuad::new(square(0.5), [1.0, 0.0, 0.0]).expect("quad");
        let far = OpaqueQuad::new(square(-0.5), [0.0, 1.0, 0.0]).expect("quad");
        let ray = Ray {
            origin: DVec3::new(0.2, 0.3, 2.0),
            direction: -DVec3::Z,
        };
        assert_eq!(near.intersect(&ray), Some(1.5));
        let (t, colour) = nearest_hit(&[far, near], &ray).expect("hit");
        assert_eq!((t, colour), (1.5, DVec3::X));
        // Behind the origin, beside the quad, or in its plane: no hit.
        let back = Ray {
            origin: DVec3::new(0.0, 0.0, -1.0),
            ..ray
        };
        assert_eq!(nearest_hit(&[near, far], &back), None);
        let beside = Ray {
            origin: DVec3::new(1.5, 0.0, 2.0),
            ..ray
        };
        assert_eq!(near.intersect(&beside), None);
        let grazing = Ray {
            origin: DVec3::new(0.0, 0.0, 0.5),
            direction: DVec3::X,
        };
        assert_eq!(near.intersect(&grazing), None);
    }

    #[test]
    fn bad_quads_say_what_is_wrong() {
        let mut bent = square(0.0);
        bent[2].z = 0.1;
        let mut collapsed = square(0.0);
        collapsed[2] = collapsed[1];
        collapsed[3] = collapsed[1];
        let mut bow_tie = square(0.0);
        bow_tie.swap(2, 3);
        let mut dart = square(0.0);
        dart[2] = DVec3::new(-0.5, -0.5, 0.0);
        for (corners, what) in [
            (bent, "planar"),
            (collapsed, "degenerate"),
            (bow_tie, "convex"),
            (dart, "convex"),
        ] {
            let error = OpaqueQuad::new(corners, [0.0; 3]).expect_err(what);
            assert!(error.contains(what), "{error}");
        }
        assert!(OpaqueQuad::new(square(0.0), [-1.0, 0.0, 0.0]).is_err());
        // Either winding is a quad.
        let mut reversed = square(0.0);
        reversed.reverse();
        assert!(OpaqueQuad::new(reversed, [0.0; 3]).is_ok());
    }
}
