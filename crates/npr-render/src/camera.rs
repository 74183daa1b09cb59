//! Cameras: orthographic and perspective projection, `look_at`, and framing a bounding box from
//! a named [`View`].
//!
//! Conventions: the camera looks along `forward`, `right = forward × up`; normalized device
//! coordinates have x to the right and y up in `[-1, 1]`, and the image's x goes right and y goes
//! down, so NDC `(-1, 1)` is the top-left corner of the image.

use glam::DVec3;
use npr_geom::Aabb;

use crate::{Orientation, RenderError, Result, View};

/// How a camera maps view space to the image.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Projection {
    /// Parallel projection; `half_height` world units from the image centre to its top edge.
    Orthographic {
        /// Half the visible height in world units.
        half_height: f64,
    },
    /// Pinhole projection with a vertical field of view; points nearer than `near` along the
    /// view axis are not drawn (their triangles are dropped, not clipped: framed cameras keep the
    /// whole mesh beyond `near`).
    Perspective {
        /// Vertical field of view in radians, in `(0, π)`.
        fov_y: f64,
        /// Distance of the near plane, positive.
        near: f64,
    },
}

/// Which projection [`Camera::frame`] builds.
#[derive(Clone, Copy, Debug, PartialEq, Default)]
pub enum Lens {
    /// [`Projection::Orthographic`], fitted to the box.
    #[default]
    Orthographic,
    /// [`Projection::Perspective`] with this vertical field of view in degrees.
    Perspective {
        /// Vertical field of view in degrees, in `(0, 180)`.
        fov_y_degrees: f64,
    },
}

/// A point projected by a [`Camera`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Projected {
    /// Normalized device x, right is positive.
    pub x: f64,
    /// Normalized device y, up is positive.
    pub y: f64,
    /// Depth key, smaller is nearer; affine in image space for both projections (view depth for
    /// orthographic, `−1 / depth` for perspective), so it can be interpolated linearly across a
    /// triangle on screen.
    pub depth: f64,
    /// `1 / depth` for perspective and 1 for orthographic: the weight that makes screen-space
    /// barycentric interpolation of vertex attributes perspective-correct.
    pub inv_w: f64,
}

/// A camera: position, orientation and projection.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Camera {
    eye: DVec3,
    forward: DVec3,
    right: DVec3,
    up: DVec3,
    projection: Projection,
}

impl Camera {
    /// A camera at `eye` looking at `target`, with `up` projected to the image's vertical.
    ///
    /// Fails when `eye == target`, `up` is zero or parallel to the view direction, or the
    /// projection's parameters are out of their domain.
    pub fn look_at(eye: DVec3, target: DVec3, up: DVec3, projection: Projection) -> Result<Self> {
        let invalid = |message: String| RenderError::InvalidArgument {
            name: "camera",
            message,
        };
        let forward = (target - eye).normalize_or_zero();
        if forward == DVec3::ZERO || !forward.is_finite() {
            return Err(invalid(format!(
                "eye {eye} and target {target} must differ"
            )));
        }
        let right = forward.cross(up).normalize_or_zero();
        if right == DVec3::ZERO || !right.is_finite() {
            return Err(invalid(format!(
                "up {up} must be non-zero and not parallel to the view direction {forward}"
            )));
        }
        match projection {
            Projection::Orthographic { half_height }
                if half_height.is_nan() || half_height <= 0.0 =>
            {
                return Err(invalid(format!(
                    "orthographic half height {half_height} must be positive"
                )));
            }
            Projection::Perspective { fov_y, near }
                if !(fov_y > 0.0 && fov_y < std::f64::consts::PI && near > 0.0) =>
            {
                return Err(invalid(format!(
                    "perspective field of view {fov_y} rad must be in (0, π) and near plane {near} positive"
                )));
            }
            _ => {}
        }
        Ok(Self {
            eye,
            forward,
            right,
            up: right.cross(forward),
            projection,
        })
    }

    /// A camera looking at `bbox` from `view`, fitted so the box fills the image of width /
    /// height ratio `aspect` but for a `margin` (a fraction of the fitted size on each side,
    /// 0.05 is a thin border).
    ///
    /// The box's projected corners are centred; a perspective camera backs off until every
    /// corner is inside the field of view. A flat or single-point box gets a non-zero size so the
    /// camera stays valid.
    pub fn frame(
        bbox: &Aabb,
        view: View,
        orientation: Orientation,
        lens: Lens,
        aspect: f64,
        margin: f64,
    ) -> Result<Self> {
        if !(aspect > 0.0 && aspect.is_finite() && margin >= 0.0 && margin.is_finite()) {
            return Err(RenderError::InvalidArgument {
                name: "framing",
                message: format!("aspect {aspect} must be positive and margin {margin} ≥ 0"),
            });
        }
        let (towards_camera, up) = view.directions(orientation);
        let forward = -towards_camera;
        let right = forward.cross(up).normalize();
        let up = right.cross(forward);
        let corners = (0..8).map(|i| {
            DVec3::new(
                if i & 1 == 0 { bbox.min.x } else { bbox.max.x },
                if i & 2 == 0 { bbox.min.y } else { bbox.max.y },
                if i & 4 == 0 { bbox.min.z } else { bbox.max.z },
            )
        });
        let (mut lo, mut hi) = (DVec3::INFINITY, DVec3::NEG_INFINITY);
        for c in corners {
            let v = DVec3::new(c.dot(right), c.dot(up), c.dot(forward));
            lo = lo.min(v);
            hi = hi.max(v);
        }
        let mid = 0.5 * (lo + hi);
        let half = 0.5 * (hi - lo);
        let scale = bbox.diagonal().max(1.0);
        let fitted = half.y.max(half.x / aspect);
        let half_height = if fitted > 1e-12 * scale {
            fitted
        } else {
            scale
        } * (1.0 + margin);
        let half_depth = half.z.max(1e-12 * scale);
        // The centre of the projected box, moved along the view axis to the box's middle.
        let target = right * mid.x + up * mid.y + forward * mid.z;
        match lens {
            Lens::Orthographic => {
                // Any distance works for a parallel projection; one box depth keeps depths small.
                let eye = target - forward * (2.0 * half_depth + half_height);
                Self::look_at(eye, target, up, Projection::Orthographic { half_height })
            }
            Lens::Perspective { fov_y_degrees } => {
                let fov_y = fov_y_degrees.to_radians();
                // The near face of the box must show `half_height`: back off from it by
                // half_height / tan(fov / 2).
                let distance = half_depth + half_height / (0.5 * fov_y).tan();
                let eye = target - forward * distance;
                let near = 0.5 * (distance - half_depth);
                Self::look_at(eye, target, up, Projection::Perspective { fov_y, near })
            }
        }
    }

    /// Camera position.
    pub fn eye(&self) -> DVec3 {
        self.eye
    }

    /// Unit view direction.
    pub fn forward(&self) -> DVec3 {
        self.forward
    }

    /// Unit image-right direction.
    pub fn right(&self) -> DVec3 {
        self.right
    }

    /// Unit image-up direction, perpendicular to [`forward`](Self::forward).
    pub fn up(&self) -> DVec3 {
        self.up
    }

    /// The projection.
    pub fn projection(&self) -> Projection {
        self.projection
    }

    /// Projects `p` for an image of width / height ratio `aspect`; `None` when `p` is not in
    /// front of a perspective camera's near plane.
    pub fn project(&self, p: DVec3, aspect: f64) -> Option<Projected> {
        let d = p - self.eye;
        let (x, y, z) = (d.dot(self.right), d.dot(self.up), d.dot(self.forward));
        match self.projection {
            Projection::Orthographic { half_height } => Some(Projected {
                x: x / (half_height * aspect),
                y: y / half_height,
                depth: z,
                inv_w: 1.0,
            }),
            Projection::Perspective { fov_y, near } => {
                if z < near {
                    return None;
                }
                let t = (0.5 * fov_y).tan();
                Some(Projected {
                    x: x / (z * t * aspect),
                    y: y / (z * t),
                    depth: -1.0 / z,
                    inv_w: 1.0 / z,
                })
            }
        }
    }

    /// Unit direction from `p` towards the camera (constant for orthographic).
    pub fn towards_eye(&self, p: DVec3) -> DVec3 {
        match self.projection {
            Projection::Orthographic { .. } => -self.forward,
            Projection::Perspective { .. } => (self.eye - p).normalize_or(-self.forward),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn unit_box() -> Aabb {
        Aabb {
            min: DVec3::splat(-1.0),
            max: DVec3::splat(1.0),
        }
    }

    #[test]
    fn look_at_rejects_degenerate() {
        let ortho = Projection::Orthographic { half_height: 1.0 };
        assert!(Camera::look_at(DVec3::ZERO, DVec3::ZERO, DVec3::Y, ortho).is_err());
        assert!(Camera::look_at(DVec3::Z, DVec3::ZERO, DVec3::Z, ortho).is_err());
        let bad = Projection::Orthographic { half_height: 0.0 };
        assert!(Camera::look_at(DVec3::Z, DVec3::ZERO, DVec3::Y, bad).is_err());
    }

    #[test]
    fn front_view_maps_box_to_image() {
        let cam = Camera::frame(
            &unit_box(),
            View::Front,
            Orientation::Y_UP,
            Lens::Orthographic,
            1.0,
            0.0,
        )
        .unwrap();
        let top_right = cam.project(DVec3::new(1.0, 1.0, 1.0), 1.0).unwrap();
        assert!((top_right.x - 1.0).abs() < 1e-12 && (top_right.y - 1.0).abs() < 1e-12);
        let near = cam.project(DVec3::new(0.0, 0.0, 1.0), 1.0).unwrap();
        let far = cam.project(DVec3::new(0.0, 0.0, -1.0), 1.0).unwrap();
        assert!(near.depth < far.depth);
    }

    #[test]
    fn perspective_frame_contains_every_corner() {
        for view in View::ALL {
            let cam = Camera::frame(
                &unit_box(),
                view,
                Orientation::Y_UP,
                Lens::Perspective {
                    fov_y_degrees: 30.0,
                },
                1.5,
                0.0,
            )
            .unwrap();
            for i in 0..8 {
                let c = DVec3::new(
                    if i & 1 == 0 { -1.0 } else { 1.0 },
                    if i & 2 == 0 { -1.0 } else { 1.0 },
                    if i & 4 == 0 { -1.0 } else { 1.0 },
                );
                let p = cam.project(c, 1.5).unwrap();
                assert!(
                    p.x.abs() <= 1.0 + 1e-9 && p.y.abs() <= 1.0 + 1e-9,
                    "{view}: {p:?}"
                );
            }
        }
    }
}
