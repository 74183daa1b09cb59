//! Grids of panels: several meshes, poses or views side by side in one labelled image.

use npr_geom::{Aabb, TriMesh};

use crate::colormap::{colorbar, colormap, finite_range};
use crate::font::{LINE_HEIGHT, draw_text, text_size};
use crate::{
    Camera, Coloring, Image, Lens, Orientation, RenderError, RenderOptions, Result, Rgb, Rgba,
    SURFACE_COLOR, View, render,
};

/// One cell of a grid: a mesh, how to colour it, where to look from, and a caption.
#[derive(Clone, Debug)]
pub struct Panel<'a> {
    /// The mesh.
    pub mesh: &'a TriMesh,
    /// Front-face colour when there are no scalars.
    pub color: Rgb,
    /// `S  #V` per-vertex scalars drawn as a viridis heat map with a colour bar, instead of
    /// `color`.
    pub scalars: Option<&'a [f64]>,
    /// Values mapped to the ends of the ramp; the scalars' finite range when `None`. Give
    /// panels that are compared the same range.
    pub scalar_range: Option<(f64, f64)>,
    /// Direction to look from.
    pub view: View,
    /// Caption drawn in the top-left corner.
    pub label: Option<String>,
}

impl<'a> Panel<'a> {
    /// `mesh` seen from `view` in [`SURFACE_COLOR`], without scalars or caption.
    pub fn new(mesh: &'a TriMesh, view: View) -> Self {
        Self {
            mesh,
            color: SURFACE_COLOR,
            scalars: None,
            scalar_range: None,
            view,
            label: None,
        }
    }

    /// With this front-face colour.
    pub fn with_color(mut self, color: Rgb) -> Self {
        self.color = color;
        self
    }

    /// With per-vertex scalars (`S  #V`) mapped to viridis over `range`.
    pub fn with_scalars(mut self, scalars: &'a [f64], range: Option<(f64, f64)>) -> Self {
        self.scalars = Some(scalars);
        self.scalar_range = range;
        self
    }

    /// With a caption.
    pub fn with_label(mut self, label: impl Into<String>) -> Self {
        self.label = Some(label.into());
        self
    }
}

/// Which panels share a camera (the one framing the union of their bounding boxes, from each
/// panel's own view). Sharing shows relative size and motion; framing each panel alone shows
/// the most detail.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum Framing {
    /// Every panel framed on its own mesh.
    #[default]
    PerPanel,
    /// The panels of a column share a camera (e.g. poses in rows, views in columns).
    PerColumn,
    /// The panels of a row share a camera (e.g. the frames of a clip in a row).
    PerRow,
    /// One camera framing every mesh of the grid.
    Shared,
}

/// How a grid is laid out and rendered.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct GridOptions {
    /// Per-panel render settings; `width` and `height` are the panel size.
    pub render: RenderOptions,
    /// The models' up and front axes.
    pub orientation: Orientation,
    /// Orthographic or perspective.
    pub lens: Lens,
    /// Which panels share a camera.
    pub framing: Framing,
    /// Border around each framed mesh, a fraction of its size.
    pub margin: f64,
    /// Pixels between panels and around the grid, in the background colour.
    pub gap: usize,
    /// Colour of captions and colour-bar numbers.
    pub text_color: Rgba,
}

impl Default for GridOptions {
    fn default() -> Self {
        Self {
            render: RenderOptions::default(),
            orientation: Orientation::Y_UP,
            lens: Lens::Orthographic,
            framing: Framing::PerPanel,
            margin: 0.08,
            gap: 4,
            text_color: [40, 40, 48, 255],
        }
    }
}

/// Renders `rows` of panels into one image: `R` rows, `C` columns (the longest row; shorter rows
/// leave cells empty), each cell `render.height by render.width` with `gap` pixels between cells
/// and around them.
///
/// Output: `(gap + R·(H + gap)) by (gap + C·(W + gap))` RGBA8. Fails on an empty grid, a panel
/// whose scalars do not match its vertex count, or invalid render options.
pub fn render_grid(rows: &[Vec<Panel<'_>>], options: &GridOptions) -> Result<Image> {
    let columns = rows.iter().map(Vec::len).max().unwrap_or(0);
    if columns == 0 {
        return Err(RenderError::InvalidArgument {
            name: "grid",
            message: "no panels to render".to_owned(),
        });
    }
    let (w, h, gap) = (options.render.width, options.render.height, options.gap);
    let mut canvas = Image::filled(
        gap + columns * (w + gap),
        gap + rows.len() * (h + gap),
        options.render.background,
    )?;
    for (r, row) in rows.iter().enumerate() {
        for (c, panel) in row.iter().enumerate() {
            let bbox = group_box(rows, r, c, options.framing);
            let camera = Camera::frame(
                &bbox,
                panel.view,
                options.orientation,
                options.lens,
                w as f64 / h as f64,
                options.margin,
            )?;
            let image = render_panel(panel, &camera, options)?;
            canvas.blit(&image, gap + c * (w + gap), gap + r * (h + gap));
        }
    }
    Ok(canvas)
}

/// `mesh` from each of `views`, side by side in one row, each panel captioned with its view.
pub fn render_views(
    mesh: &TriMesh,
    color: Rgb,
    views: &[View],
    options: &GridOptions,
) -> Result<Image> {
    let row = views
        .iter()
        .map(|&v| Panel::new(mesh, v).with_color(color).with_label(v.name()))
        .collect();
    render_grid(&[row], options)
}

/// The union of the bounding boxes of the panels sharing panel `(r, c)`'s camera.
fn group_box(rows: &[Vec<Panel<'_>>], r: usize, c: usize, framing: Framing) -> Aabb {
    let shares = |i: usize, j: usize| match framing {
        Framing::PerPanel => i == r && j == c,
        Framing::PerColumn => j == c,
        Framing::PerRow => i == r,
        Framing::Shared => true,
    };
    rows.iter()
        .enumerate()
        .flat_map(|(i, row)| {
            row.iter()
                .enumerate()
                .filter(move |&(j, _)| shares(i, j))
                .map(|(_, p)| p.mesh.bounding_box())
        })
        .reduce(|a, b| Aabb {
            min: a.min.min(b.min),
            max: a.max.max(b.max),
        })
        .expect("panel (r, c) shares its own camera")
}

/// One panel with its caption and, for scalars, a colour bar with its range.
fn render_panel(panel: &Panel<'_>, camera: &Camera, options: &GridOptions) -> Result<Image> {
    let ro = &options.render;
    let scale = (ro.height / 220).max(1);
    let pad = 2 * scale;
    let mut image = match panel.scalars {
        None => render(panel.mesh, Coloring::Uniform(panel.color), camera, ro)?,
        Some(values) => {
            if values.len() != panel.mesh.vertex_count() {
                return Err(RenderError::VertexCountMismatch {
                    mesh: panel.mesh.name().to_owned(),
                    what: "the scalar list",
                    expected: panel.mesh.vertex_count(),
                    got: values.len(),
                });
            }
            let range = panel.scalar_range.or_else(|| finite_range(values));
            let colors = colormap(values, range);
            let mut image = render(panel.mesh, Coloring::PerVertex(&colors), camera, ro)?;
            if let Some((lo, hi)) = range {
                draw_colorbar(&mut image, lo, hi, scale, options.text_color)?;
            }
            image
        }
    };
    if let Some(label) = &panel.label {
        draw_text(&mut image, pad, pad, label, scale, options.text_color);
    }
    Ok(image)
}

/// A bar along the bottom of `image`, the ends labelled `lo` and `hi`.
fn draw_colorbar(image: &mut Image, lo: f64, hi: f64, scale: usize, text: Rgba) -> Result<()> {
    let (w, h) = (image.width(), image.height());
    let pad = 2 * scale;
    let bar_w = (w * 3 / 5).max(1);
    let bar_h = (h / 48).max(3);
    let x = (w - bar_w) / 2;
    let Some(y) = h.checked_sub(LINE_HEIGHT * scale + bar_h + 2 * pad) else {
        return Ok(());
    };
    image.blit(&colorbar(bar_w, bar_h)?, x, y);
    let (lo, hi) = (format_value(lo), format_value(hi));
    let text_y = y + bar_h + pad;
    draw_text(image, x, text_y, &lo, scale, text);
    let hi_w = text_size(&hi, scale).0;
    draw_text(
        image,
        (x + bar_w).saturating_sub(hi_w),
        text_y,
        &hi,
        scale,
        text,
    );
    Ok(())
}

/// A short, readable number for a colour-bar end.
fn format_value(v: f64) -> String {
    match v.abs() {
        0.0 => "0".to_owned(),
        a if (1e-2..1e4).contains(&a) => format!("{v:.3}"),
        _ => format!("{v:.2e}"),
    }
}
