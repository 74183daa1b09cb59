//! # npr-render
//!
//! A small, deterministic software rasterizer, so meshes and results can be looked at without a
//! 3D viewer: orthographic and perspective [`Camera`]s framed from named [`View`]s, z-buffered
//! supersampled triangles with flat or smooth Lambert shading, a headlight highlight, tinted back
//! faces (inside-out or open meshes show), an optional wireframe, per-vertex colours and a
//! viridis [`colormap`](colormap::colormap) for error heat maps, labelled [`render_grid`]s of
//! panels, PNG output, and the versioned [`EvalProtocol`] that every image of the image metrics
//! (FID, KID, classifier accuracy) is rendered under.
//!
//! Deterministic: the same input gives the same pixels on any number of threads, and
//! [`write_png`] writes the same bytes for the same pixels.
//!
//! Images are `H by W` RGBA8, row-major from the top-left ([`Image`]); meshes are
//! `npr_geom::TriMesh` (`V  #V by 3`, `F  #F by 3`, counter-clockwise from outside).
//!
//! ```
//! use npr_geom::primitives::torus;
//! use npr_render::{GridOptions, Panel, View, read_png, render_grid, write_png};
//!
//! let mesh = torus(32, 16, 1.0, 0.3, 0.0, 0)?;
//! // One row of two panels: the torus from the front and from above.
//! let image = render_grid(
//!     &[vec![Panel::new(&mesh, View::Front), Panel::new(&mesh, View::Top)]],
//!     &GridOptions::default(),
//! )?;
//! let background = GridOptions::default().render.background;
//! let drawn = (0..image.height())
//!     .flat_map(|y| (0..image.width()).map(move |x| (x, y)))
//!     .filter(|&(x, y)| image.pixel(x, y) != background)
//!     .count();
//! assert!(drawn > image.width() * image.height() / 10);
//! // The PNG round trip is lossless.
//! let dir = tempfile::tempdir()?;
//! write_png(dir.path().join("torus.png"), &image)?;
//! assert_eq!(read_png(dir.path().join("torus.png"))?, image);
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```

mod camera;
mod error;
mod grid;
mod image;
mod normals;
mod options;
mod png_io;
mod protocol;
mod raster;
mod view;

pub mod colormap;
pub mod font;

pub use camera::{Camera, Lens, Projected, Projection};
pub use error::{RenderError, Result};
pub use grid::{Framing, GridOptions, Panel, render_grid, render_views};
pub use image::{Image, Rgb, Rgba};
pub use options::{BACK_FACE_COLOR, Lighting, RenderOptions, SURFACE_COLOR, Shading, Wireframe};
pub use png_io::{MAX_PIXELS, read_png, write_png};
pub use protocol::{EVAL_PROTOCOL_VERSION, EvalProtocol, IdentityFrame, ViewAngle};
pub use raster::{Coloring, render};
pub use view::{Orientation, View};
