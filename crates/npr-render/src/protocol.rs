//! The render protocol of the image metrics (FID, KID, classifier accuracy): how every image
//! that a number is computed from was made, versioned and stored beside the number, so figures
//! of two runs are compared only when their images were made alike.
//!
//! Version 1 (`EvalProtocol::v1`):
//! - four views around the identity's up axis at 45°, 135°, 225° and 315° of azimuth from its
//!   front, 20° above the horizon: each sees the legs, the body's length and one side, and no two
//!   are mirror images of each other along the front axis;
//! - orthographic, `299 by 299` (the FID Inception's input size, so no resampling happens
//!   before it), 2 × 2 supersampling, smooth Lambert shading with the default light rig, the
//!   default surface colour on white, back faces in the saturated back colour (inside-out parts
//!   are visible to the metrics, as they are to a viewer);
//! - framing per identity: every mesh of an identity (its ground truth and every shape
//!   transferred onto its template) is centred on its own bounding-box centre and seen at one
//!   scale, the template's bounding radius (largest distance of a vertex from the template's
//!   bounding-box centre) times `1 + margin`, so a transfer that shrinks or stretches the target
//!   looks shrunk or stretched, while a pose that moves the body across the scene does not leave
//!   the image.

use glam::DVec3;
use npr_geom::TriMesh;
use serde::{Deserialize, Serialize};

use crate::{
    BACK_FACE_COLOR, Camera, Coloring, Image, Lighting, Orientation, Projection, RenderError,
    RenderOptions, Result, SURFACE_COLOR, Shading, render,
};

/// The current protocol version; [`EvalProtocol::v1`] builds it.
pub const EVAL_PROTOCOL_VERSION: u32 = 1;

/// One camera direction relative to a model's [`Orientation`].
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct ViewAngle {
    /// Degrees around the up axis from the front towards the model's right.
    pub azimuth_degrees: f64,
    /// Degrees above the horizon.
    pub elevation_degrees: f64,
}

impl ViewAngle {
    /// Unit direction from the model towards the camera.
    pub fn towards_camera(&self, orientation: Orientation) -> DVec3 {
        let (a, e) = (
            self.azimuth_degrees.to_radians(),
            self.elevation_degrees.to_radians(),
        );
        let horizontal = orientation.front() * a.cos() + orientation.right() * a.sin();
        horizontal * e.cos() + orientation.up() * e.sin()
    }
}

/// How the images of the image metrics are rendered (see the module documentation).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct EvalProtocol {
    /// [`EVAL_PROTOCOL_VERSION`] when built by [`EvalProtocol::v1`].
    pub version: u32,
    /// Side of the square images in pixels.
    pub size: usize,
    /// Samples per pixel along each axis.
    pub supersample: usize,
    /// The views, one image each, in this order.
    pub views: Vec<ViewAngle>,
    /// Border around the template's bounding sphere, a fraction of its radius.
    pub margin: f64,
    /// Light rig: ambient, key, fill, specular, shininess.
    pub lighting: [f64; 5],
    /// Surface colour.
    pub surface: [u8; 3],
    /// Back-face colour.
    pub back: [u8; 3],
    /// Background colour (opaque).
    pub background: [u8; 3],
}

impl EvalProtocol {
    /// Version 1 of the protocol.
    pub fn v1() -> Self {
        let l = Lighting::default();
        Self {
            version: EVAL_PROTOCOL_VERSION,
            size: 299,
            supersample: 2,
            views: [45.0, 135.0, 225.0, 315.0]
                .map(|azimuth_degrees| ViewAngle {
                    azimuth_degrees,
                    elevation_degrees: 20.0,
                })
                .to_vec(),
            margin: 0.05,
            lighting: [l.ambient, l.key, l.fill, l.specular, l.shininess],
            surface: SURFACE_COLOR,
            back: BACK_FACE_COLOR,
            background: [255, 255, 255],
        }
    }

    /// Fails unless `other` is the same protocol, naming the first field that differs: images
    /// (or their features, or a classifier trained on them) made under two protocols are not
    /// comparable.
    pub fn check_same(&self, other: &EvalProtocol, what: &str) -> Result<()> {
        let (mine, theirs) = (self.fields(), other.fields());
        match mine.iter().zip(&theirs).find(|(a, b)| a.1 != b.1) {
            None => Ok(()),
            Some(((field, expected), (_, found))) => Err(RenderError::ProtocolMismatch {
                what: what.to_owned(),
                field,
                expected: expected.clone(),
                found: found.clone(),
            }),
        }
    }

    /// Every field by name with its value, for [`Self::check_same`]'s message.
    fn fields(&self) -> [(&'static str, String); 9] {
        [
            ("version", self.version.to_string()),
            ("size", self.size.to_string()),
            ("supersample", self.supersample.to_string()),
            ("views", format!("{:?}", self.views)),
            ("margin", self.margin.to_string()),
            ("lighting", format!("{:?}", self.lighting)),
            ("surface", format!("{:?}", self.surface)),
            ("back", format!("{:?}", self.back)),
            ("background", format!("{:?}", self.background)),
        ]
    }

    /// The render options of every image of this protocol.
    pub fn render_options(&self) -> RenderOptions {
        let [ambient, key, fill, specular, shininess] = self.lighting;
        let [r, g, b] = self.background;
        RenderOptions {
            width: self.size,
            height: self.size,
            supersample: self.supersample,
            shading: Shading::Smooth,
            lighting: Lighting {
                ambient,
                key,
                fill,
                specular,
                shininess,
            },
            back_color: self.back,
            wireframe: None,
            background: [r, g, b, 255],
        }
    }

    /// The scale of an identity's images: its template's bounding radius.
    ///
    /// Fails on a template with no extent (every vertex at one point).
    pub fn frame(&self, template: &TriMesh, orientation: Orientation) -> Result<IdentityFrame> {
        let centre = template.bounding_box().center();
        let radius = template
            .positions()
            .iter()
            .fold(0.0f64, |r, p| r.max((*p - centre).length()));
        if !(radius > 0.0 && radius.is_finite()) {
            return Err(RenderError::InvalidArgument {
                name: "template",
                message: format!(
                    "{} has bounding radius {radius}; an identity's template needs an extent",
                    template.name()
                ),
            });
        }
        Ok(IdentityFrame {
            radius,
            orientation,
        })
    }

    /// The images of `mesh` (a pose of the identity framed by `frame`), one per view: `size by
    /// size` RGBA8, opaque.
    pub fn render(&self, mesh: &TriMesh, frame: &IdentityFrame) -> Result<Vec<Image>> {
        let options = self.render_options();
        let centre = mesh.bounding_box().center();
        let half_height = frame.radius * (1.0 + self.margin);
        self.views
            .iter()
            .map(|view| {
                let towards = view.towards_camera(frame.orientation);
                // Straight down or up the up axis, the up vector would be parallel to the view.
                let up = if towards.cross(frame.orientation.up()).length() < 1e-9 {
                    -frame.orientation.front()
                } else {
                    frame.orientation.up()
                };
                let eye = centre + towards * (3.0 * half_height);
                let camera =
                    Camera::look_at(eye, centre, up, Projection::Orthographic { half_height })?;
                render(mesh, Coloring::Uniform(self.surface), &camera, &options)
            })
            .collect()
    }
}

/// The per-identity part of the framing: the template's bounding radius and the identity's
/// up and front axes.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct IdentityFrame {
    radius: f64,
    orientation: Orientation,
}

impl IdentityFrame {
    /// The template's bounding radius.
    pub fn radius(&self) -> f64 {
        self.radius
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use npr_geom::primitives::torus;

    fn covered(image: &Image) -> usize {
        image.count_not([255, 255, 255, 255])
    }

    #[test]
    fn one_opaque_image_per_view_that_ignores_where_the_pose_stands() {
        let protocol = EvalProtocol::v1();
        let mesh = torus(24, 12, 1.0, 0.3, 0.0, 1).unwrap();
        let frame = protocol.frame(&mesh, Orientation::Y_UP).unwrap();
        let images = protocol.render(&mesh, &frame).unwrap();
        assert_eq!(images.len(), 4);
        for image in &images {
            assert_eq!((image.width(), image.height()), (299, 299));
            assert!(image.as_rgba().chunks(4).all(|p| p[3] == 255));
            assert!(covered(image) > 299 * 299 / 10);
        }
        let moved = mesh
            .with_positions(
                "moved",
                mesh.positions()
                    .iter()
                    .map(|p| *p + DVec3::new(0.5, 0.25, -1.0))
                    .collect(),
            )
            .unwrap();
        assert_eq!(protocol.render(&moved, &frame).unwrap(), images);
        // A pose that shrinks the identity looks smaller: the scale is the template's.
        let shrunk = mesh
            .with_positions(
                "shrunk",
                mesh.positions().iter().map(|p| *p * 0.5).collect(),
            )
            .unwrap();
        let small = protocol.render(&shrunk, &frame).unwrap();
        assert!(covered(&small[0]) * 3 < covered(&images[0]));
    }

    #[test]
    fn another_protocol_is_refused_by_name() {
        let protocol = EvalProtocol::v1();
        protocol.check_same(&EvalProtocol::v1(), "cache").unwrap();
        let other = EvalProtocol {
            size: 128,
            ..EvalProtocol::v1()
        };
        let message = protocol
            .check_same(&other, "renders/horse")
            .unwrap_err()
            .to_string();
        assert!(
            message.contains("renders/horse") && message.contains("size is 128"),
            "{message}"
        );
    }

    #[test]
    fn a_template_without_extent_is_refused() {
        let mesh = torus(8, 6, 1.0, 0.3, 0.0, 1).unwrap();
        let point = mesh
            .with_positions("point", vec![DVec3::ZERO; mesh.vertex_count()])
            .unwrap();
        let message = EvalProtocol::v1()
            .frame(&point, Orientation::Y_UP)
            .unwrap_err()
            .to_string();
        assert!(
            message.contains("point") && message.contains("extent"),
            "{message}"
        );
    }
}
