//! What a render looks like: image size, supersampling, shading, lighting, colours, wireframe.

use crate::{Rgb, Rgba};

/// How surface normals are chosen.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum Shading {
    /// One normal per face: shows the tessellation.
    Flat,
    /// Area-weighted vertex normals interpolated across faces (perspective-correct).
    #[default]
    Smooth,
}

/// Light rig, fixed to the camera so every view of a model is lit alike.
///
/// A pixel's colour is `base · (ambient + key · max(0, n·k) + fill · max(0, n·v)) +
/// specular · max(0, n·v)^shininess`, with `n` the unit normal, `v` the unit direction to the
/// eye and `k` the key light direction (from above-left of the camera).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Lighting {
    /// Light everywhere, so faces turned away from both lights are not black.
    pub ambient: f64,
    /// Strength of the key light from the upper left of the camera, which shows the form.
    pub key: f64,
    /// Strength of the headlight's diffuse term, which keeps the silhouette's surroundings lit.
    pub fill: f64,
    /// Strength of the headlight's specular highlight; 0 turns it off.
    pub specular: f64,
    /// Phong exponent of the highlight.
    pub shininess: f64,
}

impl Default for Lighting {
    fn default() -> Self {
        Self {
            ambient: 0.15,
            key: 0.55,
            fill: 0.35,
            specular: 0.15,
            shininess: 32.0,
        }
    }
}

/// Edges of the visible triangles drawn over the shading.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Wireframe {
    /// Line colour.
    pub color: Rgb,
    /// Line width in output pixels.
    pub width: f64,
}

impl Default for Wireframe {
    fn default() -> Self {
        Self {
            color: [30, 30, 40],
            width: 1.0,
        }
    }
}

/// Everything about a render but the mesh, its colours and the camera.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RenderOptions {
    /// Output width `W` in pixels.
    pub width: usize,
    /// Output height `H` in pixels.
    pub height: usize,
    /// Samples per pixel along each axis (1 to 4): 2 is 2×2 = 4 samples, box-filtered.
    pub supersample: usize,
    /// Flat or smooth normals.
    pub shading: Shading,
    /// The light rig.
    pub lighting: Lighting,
    /// Colour of back faces, so inside-out parts and the inside of open meshes stand out.
    pub back_color: Rgb,
    /// Edge overlay, off when `None`.
    pub wireframe: Option<Wireframe>,
    /// Colour where no triangle is.
    pub background: Rgba,
}

impl Default for RenderOptions {
    fn default() -> Self {
        Self {
            width: 512,
            height: 512,
            supersample: 2,
            shading: Shading::Smooth,
            lighting: Lighting::default(),
            back_color: BACK_FACE_COLOR,
            wireframe: None,
            background: [255, 255, 255, 255],
        }
    }
}

/// The default surface colour, a light blue-grey that shows shading well on white.
pub const SURFACE_COLOR: Rgb = [178, 190, 210];

/// The default back-face colour: a saturated red-orange no heat-map or surface colour uses.
pub const BACK_FACE_COLOR: Rgb = [225, 80, 50];
