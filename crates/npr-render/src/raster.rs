//! The rasterizer: z-buffered, supersampled triangles, then deferred shading and a box filter.
//!
//! Two passes over a `H·s by W·s` sample buffer (`s` the supersampling factor). The raster pass
//! splits the buffer into bands of rows, one rayon task each, and draws every triangle touching
//! a band into it in face order; a sample keeps the nearest face, the earlier face on a depth
//! tie. The shade pass lights each visible sample and averages the `s by s` samples of every
//! output pixel, one task per output row. Each sample depends only on the mesh and its position,
//! never on the order tasks run in, so the output is the same bytes on any number of threads.
//!
//! Coverage: a sample at the centre of its cell is covered when it is inside the triangle or on
//! its edge, so a closed mesh has no cracks between faces.

use glam::DVec3;
use npr_geom::TriMesh;
use rayon::prelude::*;

use crate::normals::{face_normals, vertex_normals};
use crate::{Camera, Image, RenderError, RenderOptions, Result, Rgb, Shading};

/// Surface colours of a render.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Coloring<'a> {
    /// One colour for every front face.
    Uniform(Rgb),
    /// `C  #V by 3` colours, interpolated across faces (heat maps from [`crate::colormap`]).
    PerVertex(&'a [Rgb]),
}

/// Rows of samples per raster task: small enough to balance two to sixteen cores on a 512-pixel
/// image, large enough that the per-band scan over all triangles' bounding boxes stays cheap.
const BAND_ROWS: usize = 16;

/// No face covers the sample.
const EMPTY: u32 = u32::MAX;

/// The nearest face at one sample and where in it the sample lies.
#[derive(Clone, Copy)]
struct Sample {
    depth: f64,
    face: u32,
    /// Screen-space barycentric coordinates of corners 1 and 2 (corner 0 has the rest).
    b1: f32,
    b2: f32,
}

/// A vertex in sample-pixel coordinates (x right, y down).
#[derive(Clone, Copy)]
struct ScreenVertex {
    x: f64,
    y: f64,
    depth: f64,
    inv_w: f64,
}

/// A face as seen by the camera.
struct ScreenTriangle {
    v: [ScreenVertex; 3],
    /// Twice the signed screen area; negative when the face's front is towards the camera.
    area: f64,
    /// Inclusive sample ranges of the bounding box.
    x: (usize, usize),
    y: (usize, usize),
    /// Distance in sample pixels from each corner to the opposite edge, for the wireframe.
    heights: [f64; 3],
}

fn edge(a: ScreenVertex, b: ScreenVertex, px: f64, py: f64) -> f64 {
    (b.x - a.x) * (py - a.y) - (b.y - a.y) * (px - a.x)
}

/// Renders `mesh` into an `H by W` RGBA8 image (`W`, `H` from `options`).
///
/// Fails when the image size or supersampling factor is out of range, or when per-vertex
/// colours do not match the vertex count.
pub fn render(
    mesh: &TriMesh,
    coloring: Coloring<'_>,
    camera: &Camera,
    options: &RenderOptions,
) -> Result<Image> {
    let (w, h, s) = (options.width, options.height, options.supersample);
    if !(1..=4).contains(&s) {
        return Err(RenderError::InvalidArgument {
            name: "supersample",
            message: format!("{s} samples per axis; use 1 to 4"),
        });
    }
    let mut image = Image::filled(w, h, options.background)?;
    if let Coloring::PerVertex(colors) = coloring
        && colors.len() != mesh.vertex_count()
    {
        return Err(RenderError::VertexCountMismatch {
            mesh: mesh.name().to_owned(),
            what: "the colour list",
            expected: mesh.vertex_count(),
            got: colors.len(),
        });
    }
    let (sw, sh) = (w * s, h * s);
    let aspect = w as f64 / h as f64;
    let screen: Vec<Option<ScreenVertex>> = mesh
        .positions()
        .par_iter()
        .map(|&p| {
            camera.project(p, aspect).map(|q| ScreenVertex {
                x: 0.5 * (q.x + 1.0) * sw as f64,
                y: 0.5 * (1.0 - q.y) * sh as f64,
                depth: q.depth,
                inv_w: q.inv_w,
            })
        })
        .collect();
    let triangles: Vec<Option<ScreenTriangle>> = mesh
        .faces()
        .par_iter()
        .map(|&[a, b, c]| screen_triangle(&screen, [a, b, c], sw, sh))
        .collect();
    let samples = rasterize(&triangles, sw, sh);
    let shader = Shader::new(mesh, coloring, camera, options, &triangles);
    image
        .as_rgba_mut()
        .par_chunks_mut(4 * w)
        .enumerate()
        .for_each(|(y, row)| {
            for (x, out) in row.chunks_exact_mut(4).enumerate() {
                let mut sum = [0f64; 4];
                for sy in y * s..(y + 1) * s {
                    for sample in &samples[sy * sw + x * s..sy * sw + (x + 1) * s] {
                        let c = shader.shade(sample);
                        for (acc, v) in sum.iter_mut().zip(c) {
                            *acc += v;
                        }
                    }
                }
                let n = (s * s) as f64;
                for (o, v) in out.iter_mut().zip(sum) {
                    *o = (v / n).round().clamp(0.0, 255.0) as u8;
                }
            }
        });
    Ok(image)
}

/// The face `[a, b, c]` on screen; `None` when it is degenerate there, behind the near plane or
/// covers no sample.
fn screen_triangle(
    screen: &[Option<ScreenVertex>],
    [a, b, c]: [u32; 3],
    sw: usize,
    sh: usize,
) -> Option<ScreenTriangle> {
    let v = [
        screen[a as usize]?,
        screen[b as usize]?,
        screen[c as usize]?,
    ];
    let area = edge(v[0], v[1], v[2].x, v[2].y);
    if area == 0.0 || !area.is_finite() {
        return None;
    }
    // Sample centres are at i + 0.5: the covered indices are ceil(min − 0.5) ..= floor(max − 0.5).
    let range = |lo: f64, hi: f64, n: usize| -> Option<(usize, usize)> {
        let first = (lo - 0.5).ceil().max(0.0);
        let last = (hi - 0.5).floor().min(n as f64 - 1.0);
        (first <= last).then_some((first as usize, last as usize))
    };
    let (xs, ys) = (v.map(|p| p.x), v.map(|p| p.y));
    let x = range(
        xs.into_iter().fold(f64::INFINITY, f64::min),
        xs.into_iter().fold(f64::NEG_INFINITY, f64::max),
        sw,
    )?;
    let y = range(
        ys.into_iter().fold(f64::INFINITY, f64::min),
        ys.into_iter().fold(f64::NEG_INFINITY, f64::max),
        sh,
    )?;
    let len = |p: ScreenVertex, q: ScreenVertex| (q.x - p.x).hypot(q.y - p.y);
    let heights = [
        area.abs() / len(v[1], v[2]),
        area.abs() / len(v[2], v[0]),
        area.abs() / len(v[0], v[1]),
    ];
    Some(ScreenTriangle {
        v,
        area,
        x,
        y,
        heights,
    })
}

/// The `sh by sw` sample buffer: nearest face per sample.
fn rasterize(triangles: &[Option<ScreenTriangle>], sw: usize, sh: usize) -> Vec<Sample> {
    let empty = Sample {
        depth: f64::INFINITY,
        face: EMPTY,
        b1: 0.0,
        b2: 0.0,
    };
    let mut samples = vec![empty; sw * sh];
    samples
        .par_chunks_mut(sw * BAND_ROWS)
        .enumerate()
        .for_each(|(band, chunk)| {
            let top = band * BAND_ROWS;
            let bottom = top + chunk.len() / sw - 1;
            for (f, t) in triangles.iter().enumerate() {
                let Some(t) = t else { continue };
                if t.y.1 < top || t.y.0 > bottom {
                    continue;
                }
                let inv_area = 1.0 / t.area;
                for sy in t.y.0.max(top)..=t.y.1.min(bottom) {
                    let py = sy as f64 + 0.5;
                    let row = &mut chunk[(sy - top) * sw..(sy - top + 1) * sw];
                    for (sx, sample) in (t.x.0..).zip(&mut row[t.x.0..=t.x.1]) {
                        let px = sx as f64 + 0.5;
                        // Dividing by the signed area makes all three non-negative inside,
                        // whichever way the face winds on screen.
                        let b0 = edge(t.v[1], t.v[2], px, py) * inv_area;
                        let b1 = edge(t.v[2], t.v[0], px, py) * inv_area;
                        let b2 = edge(t.v[0], t.v[1], px, py) * inv_area;
                        if b0 < 0.0 || b1 < 0.0 || b2 < 0.0 {
                            continue;
                        }
                        let depth = b0 * t.v[0].depth + b1 * t.v[1].depth + b2 * t.v[2].depth;
                        if depth < sample.depth {
                            *sample = Sample {
                                depth,
                                face: f as u32,
                                b1: b1 as f32,
                                b2: b2 as f32,
                            };
                        }
                    }
                }
            }
        });
    samples
}

/// Everything the shade pass needs, gathered once per render.
struct Shader<'a> {
    mesh: &'a TriMesh,
    coloring: Coloring<'a>,
    camera: &'a Camera,
    options: &'a RenderOptions,
    triangles: &'a [Option<ScreenTriangle>],
    face_normals: Vec<DVec3>,
    /// Empty for flat shading.
    vertex_normals: Vec<DVec3>,
    key: DVec3,
    /// Half the wireframe width in sample pixels.
    half_line: f64,
}

impl<'a> Shader<'a> {
    fn new(
        mesh: &'a TriMesh,
        coloring: Coloring<'a>,
        camera: &'a Camera,
        options: &'a RenderOptions,
        triangles: &'a [Option<ScreenTriangle>],
    ) -> Self {
        let vertex_normals = match options.shading {
            Shading::Flat => Vec::new(),
            Shading::Smooth => vertex_normals(mesh),
        };
        Self {
            mesh,
            coloring,
            camera,
            options,
            triangles,
            face_normals: face_normals(mesh),
            vertex_normals,
            key: (camera.up() * 0.6 - camera.right() * 0.4 - camera.forward() * 0.7).normalize(),
            half_line: options
                .wireframe
                .map_or(0.0, |wf| 0.5 * wf.width * options.supersample as f64),
        }
    }

    /// RGBA in `[0, 255]` of one sample.
    fn shade(&self, sample: &Sample) -> [f64; 4] {
        if sample.face == EMPTY {
            return self.options.background.map(f64::from);
        }
        let f = sample.face as usize;
        let t = self.triangles[f]
            .as_ref()
            .expect("only drawn triangles own samples");
        let screen = [
            1.0 - sample.b1 as f64 - sample.b2 as f64,
            sample.b1 as f64,
            sample.b2 as f64,
        ];
        if let Some(wf) = self.options.wireframe {
            let distance = (0..3)
                .map(|i| screen[i] * t.heights[i])
                .fold(f64::INFINITY, f64::min);
            if distance < self.half_line {
                let [r, g, b] = wf.color;
                return [r as f64, g as f64, b as f64, 255.0];
            }
        }
        // Perspective-correct weights for attributes; the screen weights are right for depth only.
        let weighted = std::array::from_fn::<f64, 3, _>(|i| screen[i] * t.v[i].inv_w);
        let total: f64 = weighted.iter().sum();
        let q = weighted.map(|x| x / total);
        let corners = self.mesh.faces()[f].map(|v| v as usize);
        let p: DVec3 = (0..3)
            .map(|i| self.mesh.positions()[corners[i]] * q[i])
            .sum();
        let view = self.camera.towards_eye(p);
        let face_normal = self.face_normals[f];
        let mut n = match self.options.shading {
            Shading::Flat => face_normal,
            Shading::Smooth => (0..3)
                .map(|i| self.vertex_normals[corners[i]] * q[i])
                .sum::<DVec3>()
                .normalize_or(face_normal),
        };
        if n == DVec3::ZERO {
            n = view;
        }
        let front = t.area < 0.0;
        let base = if front {
            match self.coloring {
                Coloring::Uniform(c) => c.map(f64::from),
                Coloring::PerVertex(colors) => std::array::from_fn(|ch| {
                    (0..3).map(|i| q[i] * colors[corners[i]][ch] as f64).sum()
                }),
            }
        } else {
            n = -n;
            self.options.back_color.map(f64::from)
        };
        let l = &self.options.lighting;
        let nv = n.dot(view).max(0.0);
        let diffuse = l.ambient + l.key * n.dot(self.key).max(0.0) + l.fill * nv;
        let highlight = 255.0 * l.specular * nv.powf(l.shininess);
        let [r, g, b] = base.map(|c| (c * diffuse + highlight).clamp(0.0, 255.0));
        [r, g, b, 255.0]
    }
}
