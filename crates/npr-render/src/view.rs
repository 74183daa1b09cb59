//! Named views of a mesh and the orientation (up and front axes) they are named against.

use std::fmt;
use std::str::FromStr;

use glam::DVec3;

use crate::{RenderError, Result};

/// The up and front axes of a model: which world direction is "up" on screen and which side of
/// the model is its front.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Orientation {
    up: DVec3,
    front: DVec3,
}

impl Orientation {
    /// +Y up, front towards +Z: glTF's convention, and that of Sumner's animals.
    pub const Y_UP: Self = Self {
        up: DVec3::Y,
        front: DVec3::Z,
    };

    /// +Z up, front towards −Y: Blender's and most CAD tools' convention.
    pub const Z_UP: Self = Self {
        up: DVec3::Z,
        front: DVec3::NEG_Y,
    };

    /// Any orientation; `up` and `front` need not be unit but must be perpendicular.
    pub fn new(up: DVec3, front: DVec3) -> Result<Self> {
        let (u, f) = (up.normalize_or_zero(), front.normalize_or_zero());
        if u == DVec3::ZERO || f == DVec3::ZERO || u.dot(f).abs() > 1e-9 {
            return Err(RenderError::InvalidArgument {
                name: "orientation",
                message: format!("up {up} and front {front} must be non-zero and perpendicular"),
            });
        }
        Ok(Self { up: u, front: f })
    }

    /// Unit up axis.
    pub fn up(&self) -> DVec3 {
        self.up
    }

    /// Unit front axis (from the model towards a viewer in front of it).
    pub fn front(&self) -> DVec3 {
        self.front
    }

    /// Unit right axis `up × front`: the right-hand side of a viewer in front of the model, so
    /// that (right, up, front) is right-handed like a camera's (x, y, −forward).
    pub fn right(&self) -> DVec3 {
        self.up.cross(self.front)
    }
}

impl Default for Orientation {
    fn default() -> Self {
        Self::Y_UP
    }
}

/// A named direction to look at a model from, relative to its [`Orientation`].
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum View {
    /// From the front, looking along −front.
    Front,
    /// From behind.
    Back,
    /// From the viewer's left of the front camera (−right).
    Left,
    /// From the viewer's right of the front camera (+right).
    Right,
    /// From above, looking down, the front of the model at the bottom of the image.
    Top,
    /// From front-right and above: 45° of azimuth, 25° of elevation.
    ThreeQuarter,
}

impl View {
    /// Every view, in the order of this enum.
    pub const ALL: [View; 6] = [
        View::Front,
        View::Back,
        View::Left,
        View::Right,
        View::Top,
        View::ThreeQuarter,
    ];

    /// The name accepted by [`FromStr`] and shown in labels.
    pub fn name(self) -> &'static str {
        match self {
            View::Front => "front",
            View::Back => "back",
            View::Left => "left",
            View::Right => "right",
            View::Top => "top",
            View::ThreeQuarter => "three-quarter",
        }
    }

    /// Unit direction from the model towards the camera, and the camera's unit up vector.
    pub fn directions(self, orientation: Orientation) -> (DVec3, DVec3) {
        let (up, front, right) = (orientation.up(), orientation.front(), orientation.right());
        match self {
            View::Front => (front, up),
            View::Back => (-front, up),
            View::Left => (-right, up),
            View::Right => (right, up),
            View::Top => (up, -front),
            View::ThreeQuarter => {
                let (azimuth, elevation) = (45f64.to_radians(), 25f64.to_radians());
                let horizontal = front * azimuth.cos() + right * azimuth.sin();
                (horizontal * elevation.cos() + up * elevation.sin(), up)
            }
        }
    }
}

impl fmt::Display for View {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

impl FromStr for View {
    type Err = RenderError;

    /// Parses a view name (case-insensitive; `3/4`, `three_quarter` and `threequarter` also name
    /// the three-quarter view).
    fn from_str(s: &str) -> Result<Self> {
        let lower = s.trim().to_ascii_lowercase();
        match lower.as_str() {
            "three_quarter" | "threequarter" | "3/4" => return Ok(View::ThreeQuarter),
            _ => {}
        }
        View::ALL
            .into_iter()
            .find(|v| v.name() == lower)
            .ok_or_else(|| RenderError::InvalidArgument {
                name: "view",
                message: format!(
                    "unknown view {s:?}; use one of {}",
                    View::ALL.map(View::name).join(", ")
                ),
            })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn right_is_plus_x_for_y_up() {
        assert_eq!(Orientation::Y_UP.right(), DVec3::X);
        assert_eq!(Orientation::Z_UP.right(), DVec3::X);
    }

    #[test]
    fn parses_names() {
        for v in View::ALL {
            assert_eq!(v.name().parse::<View>().unwrap(), v);
        }
        assert_eq!("3/4".parse::<View>().unwrap(), View::ThreeQuarter);
        assert!("diagonal".parse::<View>().is_err());
    }
}
