//! glTF 2.0 export of a motion sequence as morph targets, for viewing in Blender and three.js.
//!
//! A motion sequence is a base mesh and N frames with its connectivity. It is written as one
//! mesh with one triangle primitive holding the base, one morph target per frame holding the
//! frame's displacement from the base, and one animation whose `weights` channel switches from
//! target to target at the frame rate.
//!
//! Inputs:
//! - `base`: `V  #V by 3` positions, `F  #F by 3` faces
//! - `frames`: N meshes, each `V  #V by 3` positions on the base's face list
//!
//! Output: one `.glb` or `.gltf` file, laid out as [`write_morph_animation`] documents.

use std::collections::BTreeMap;
use std::path::Path;

use base64::Engine as _;
use glam::DVec3;
use gltf::json::accessor::{ComponentType, GenericComponentType, Type};
use gltf::json::animation::{Channel, Interpolation, Property, Sampler, Target};
use gltf::json::buffer::{self, View};
use gltf::json::mesh::{Mode, MorphTarget, Primitive, Semantic};
use gltf::json::validation::Checked::Valid;
use gltf::json::{Accessor, Animation, Asset, Buffer, Index, Mesh, Node, Root, Scene, Value};

use npr_geom::{GeomError, Result, TriMesh};

/// How [`write_morph_animation`] and the in-memory encoders write a motion sequence.
#[derive(Clone, Debug, PartialEq)]
pub struct MorphExportOptions {
    /// Name of the mesh, its node and the animation (Blender shows it as the object and action
    /// name, three.js as the mesh and clip name).
    pub name: String,
    /// Frames per second: frame k is shown at `k / frame_rate` seconds. Must be finite and
    /// positive.
    pub frame_rate: f64,
    /// Also store per-frame normal displacements, so that a deformed frame is lit with its own
    /// normals instead of the base's. Adds `12·#V` bytes per frame.
    pub morph_normals: bool,
}

impl Default for MorphExportOptions {
    /// `"motion"` at 30 frames per second, with morph normals.
    fn default() -> Self {
        Self {
            name: "motion".to_owned(),
            frame_rate: 30.0,
            morph_normals: true,
        }
    }
}

/// Writes the motion sequence `base` + `frames` to `path`: binary glTF for a `.glb` extension,
/// glTF JSON with an embedded base64 `data:` buffer for `.gltf` (case-insensitive).
///
/// Inputs: `base` with `V  #V by 3` positions and `F  #F by 3` faces; N `frames`, each
/// `V  #V by 3` on the base's face list.
///
/// Output: one mesh with one triangle primitive, its node and a scene, asset generator `"npr"`;
/// all floats f32, every buffer view 4-byte aligned:
/// - `POSITION  #V by 3` base positions, with `min`/`max`
/// - `NORMAL  #V by 3` area-weighted unit vertex normals of the base
/// - indices `3#F` u32, the faces in order
/// - morph target k: `POSITION  #V by 3` displacements `frame_k − base`, with `min`/`max`, and
///   (with [`MorphExportOptions::morph_normals`]) `NORMAL  #V by 3` displacements
///   `normal(frame_k) − normal(base)`
/// - mesh `weights`: N zeros (the base shows when the file is not animated); mesh
///   `extras.targetNames`: the N frame names ([`TriMesh::name`] of `frames[k]`; rename frames
///   with [`TriMesh::set_name`] to choose them), which three.js turns into
///   `morphTargetDictionary` and Blender into shape key names
/// - one animation with one `weights` channel: sampler input `N` times `k / frame_rate` (with
///   `min`/`max`), output `N by N` weights (keyframe k has weight 1 on target k and 0
///   elsewhere), LINEAR interpolation
///
/// LINEAR rather than STEP: between keyframes k and k+1 the weights are `(1 − s, s)`, and because
/// every target is a displacement from the same base, the displayed shape is exactly
/// `(1 − s)·frame_k + s·frame_{k+1}`. Playback is therefore smooth at any display rate and hits
/// every frame exactly at its time, where STEP would hold each frame for `1 / frame_rate` seconds
/// and stutter whenever the viewer draws faster than the sequence was sampled.
///
/// Size: the weights grow as N², so a few thousand frames are practical per file; a sequence
/// whose binary data would exceed the 4 GiB a GLB can address is rejected (for `.gltf` too)
/// before anything is allocated.
///
/// Fails with [`GeomError::GltfExport`] for any other extension and for the problems listed at
/// [`morph_animation_glb`], and with [`GeomError::Io`] when the file cannot be written. Nothing
/// is written when the sequence is rejected.
pub fn write_morph_animation(
    path: impl AsRef<Path>,
    base: &TriMesh,
    frames: &[TriMesh],
    options: &MorphExportOptions,
) -> Result<()> {
    let path = path.as_ref();
    let destination = path.display().to_string();
    let extension = path.extension().and_then(|e| e.to_str()).unwrap_or("");
    let bytes = if extension.eq_ignore_ascii_case("glb") {
        encode(&destination, base, frames, options)?.glb(&destination)?
    } else if extension.eq_ignore_ascii_case("gltf") {
        encode(&destination, base, frames, options)?
            .gltf(&destination)?
            .into_bytes()
    } else {
        let found = match path.extension() {
            Some(e) => format!("the extension `.{}`", e.to_string_lossy()),
            None => "no extension".to_owned(),
        };
        return Err(export_error(
            &destination,
            "file name",
            format!(
                "{found} names neither format; name the file `*.glb` (binary glTF) or `*.gltf` \
                 (glTF JSON with an embedded buffer)"
            ),
        ));
    };
    std::fs::write(path, bytes).map_err(|source| GeomError::Io {
        path: path.to_path_buf(),
        source,
    })
}

/// The motion sequence `base` + `frames` as the bytes of a `.glb` file laid out as
/// [`write_morph_animation`] documents: a 12-byte header, the JSON chunk padded with spaces and the
/// BIN chunk padded with zeros to multiples of 4 bytes.
///
/// Fails with
/// - [`GeomError::InvalidArgument`] (`frames`) when `frames` is empty, (`frame_rate`) when the
///   frame rate is not finite and positive or its keyframe times do not increase in f32;
/// - [`GeomError::ConnectivityMismatch`] when a frame's vertex count or face list differs from
///   the base's (the pose label names the frame index);
/// - [`GeomError::GltfExport`] naming the frame and vertex when a position or displacement does
///   not fit in an f32, and when the binary data would exceed 4 GiB.
pub fn morph_animation_glb(
    base: &TriMesh,
    frames: &[TriMesh],
    options: &MorphExportOptions,
) -> Result<Vec<u8>> {
    let destination = "GLB bytes";
    encode(destination, base, frames, options)?.glb(destination)
}

/// The motion sequence `base` + `frames` as the text of a `.gltf` file laid out as
/// [`write_morph_animation`] documents, its buffer embedded as a base64 `data:` URI.
///
/// Fails as [`morph_animation_glb`] does.
pub fn morph_animation_gltf(
    base: &TriMesh,
    frames: &[TriMesh],
    options: &MorphExportOptions,
) -> Result<String> {
    let destination = "glTF JSON";
    encode(destination, base, frames, options)?.gltf(destination)
}

/// GLB file header: magic, version, total length.
const GLB_HEADER: usize = 12;
/// GLB chunk header: chunk length, chunk type.
const CHUNK_HEADER: usize = 8;

fn export_error(
    destination: &str,
    element: impl Into<String>,
    message: impl Into<String>,
) -> GeomError {
    GeomError::GltfExport {
        destination: destination.to_owned(),
        element: element.into(),
        message: message.into(),
    }
}

/// The glTF JSON (with `extras` added) and its single binary buffer, not yet framed.
struct Encoded {
    json: Value,
    bin: Vec<u8>,
}

impl Encoded {
    fn glb(self, destination: &str) -> Result<Vec<u8>> {
        let mut json = gltf::json::serialize::to_vec(&self.json)
            .map_err(|e| export_error(destination, "JSON", format!("serialization failed: {e}")))?;
        pad4(&mut json, b' ');
        // `encode` keeps the buffer a multiple of 4 bytes; padding again keeps the chunk valid
        // whatever it does.
        let mut bin = self.bin;
        pad4(&mut bin, 0);
        let total = GLB_HEADER + CHUNK_HEADER + json.len() + CHUNK_HEADER + bin.len();
        let too_large = || {
            export_error(
                destination,
                "GLB",
                format!(
                    "the file would be {total} bytes, more than the 4 GiB a GLB can hold; export \
                     fewer frames per file or a coarser mesh"
                ),
            )
        };
        let total_u32 = u32::try_from(total).map_err(|_| too_large())?;
        let json_len = u32::try_from(json.len()).map_err(|_| too_large())?;
        let bin_len = u32::try_from(bin.len()).map_err(|_| too_large())?;
        let mut out = Vec::with_capacity(total);
        out.extend_from_slice(b"glTF");
        out.extend_from_slice(&2u32.to_le_bytes());
        out.extend_from_slice(&total_u32.to_le_bytes());
        out.extend_from_slice(&json_len.to_le_bytes());
        out.extend_from_slice(b"JSON");
        out.extend_from_slice(&json);
        out.extend_from_slice(&bin_len.to_le_bytes());
        out.extend_from_slice(b"BIN\0");
        out.extend_from_slice(&bin);
        Ok(out)
    }

    fn gltf(mut self, destination: &str) -> Result<String> {
        let uri = format!(
            "data:application/octet-stream;base64,{}",
            base64::engine::general_purpose::STANDARD.encode(&self.bin)
        );
        if let Some(buffer) = self
            .json
            .get_mut("buffers")
            .and_then(|b| b.get_mut(0))
            .and_then(Value::as_object_mut)
        {
            buffer.insert("uri".to_owned(), Value::from(uri));
        }
        gltf::json::serialize::to_string_pretty(&self.json)
            .map_err(|e| export_error(destination, "JSON", format!("serialization failed: {e}")))
    }
}

fn pad4(bytes: &mut Vec<u8>, fill: u8) {
    bytes.resize(bytes.len().next_multiple_of(4), fill);
}

/// Checks the sequence and builds the JSON and the binary buffer.
fn encode(
    destination: &str,
    base: &TriMesh,
    frames: &[TriMesh],
    options: &MorphExportOptions,
) -> Result<Encoded> {
    if frames.is_empty() {
        return Err(GeomError::InvalidArgument {
            name: "frames",
            message: format!(
                "no frames to animate the base mesh `{}` with; pass at least one frame",
                base.name()
            ),
        });
    }
    let rate = options.frame_rate;
    if !(rate.is_finite() && rate > 0.0) {
        return Err(GeomError::InvalidArgument {
            name: "frame_rate",
            message: format!(
                "the frame rate {rate} is not a finite positive number of frames per second; \
                 pass for example 30"
            ),
        });
    }
    for (k, frame) in frames.iter().enumerate() {
        base.check_same_connectivity(frame).map_err(|e| match e {
            GeomError::ConnectivityMismatch {
                template,
                pose,
                detail,
            } => GeomError::ConnectivityMismatch {
                template,
                pose: format!("{pose} (frame {k})"),
                detail,
            },
            other => other,
        })?;
    }
    let times = keyframe_times(frames.len(), rate)?;
    let size = buffer_size(destination, base, frames.len(), options.morph_normals)?;

    let mut enc = Encoder {
        root: Root {
            asset: Asset {
                generator: Some("npr".to_owned()),
                ..Asset::default()
            },
            ..Root::default()
        },
        bin: Vec::with_capacity(size),
    };

    // The base: positions, normals, indices.
    let base_label = format!("base mesh `{}`", base.name());
    let base_f32 = base
        .positions()
        .iter()
        .enumerate()
        .map(|(v, &p)| {
            to_f32(
                destination,
                p,
                || format!("{base_label} vertex {v}"),
                "position",
            )
        })
        .collect::<Result<Vec<_>>>()?;
    let position = enc.vec3(&base_f32, true, true);
    let base_normals = vertex_normals(base, |_| DVec3::Z);
    let normal_f32: Vec<[f32; 3]> = base_normals.iter().map(|n| n.as_vec3().into()).collect();
    let normal = enc.vec3(&normal_f32, false, true);
    let indices = enc.indices(base.faces());

    // One morph target per frame.
    let mut targets = Vec::with_capacity(frames.len());
    let mut displacement = Vec::with_capacity(base.vertex_count());
    for (k, frame) in frames.iter().enumerate() {
        let label = |v: usize| format!("frame {k} (`{}`) vertex {v}", frame.name());
        displacement.clear();
        for (v, (&p, &b)) in frame.positions().iter().zip(base.positions()).enumerate() {
            to_f32(destination, p, || label(v), "position")?;
            displacement.push(to_f32(destination, p - b, || label(v), "displacement")?);
        }
        let positions = enc.vec3(&displacement, true, true);
        let normals = options.morph_normals.then(|| {
            let n = vertex_normals(frame, |v| base_normals[v]);
            let d: Vec<[f32; 3]> = n
                .iter()
                .zip(&base_normals)
                .map(|(n, b)| (*n - *b).as_vec3().into())
                .collect();
            enc.vec3(&d, false, true)
        });
        targets.push(MorphTarget {
            positions: Some(positions),
            normals,
            tangents: None,
        });
    }

    // The animation: keyframe k shows target k.
    let input = enc.times(&times);
    let n = frames.len();
    let weights: Vec<f32> = (0..n * n)
        .map(|i| if i / n == i % n { 1.0 } else { 0.0 })
        .collect();
    let output = enc.scalars(&weights);

    let mut attributes = BTreeMap::new();
    attributes.insert(Valid(Semantic::Positions), position);
    attributes.insert(Valid(Semantic::Normals), normal);
    let mesh = enc.root.push(Mesh {
        extensions: None,
        extras: Default::default(),
        name: Some(options.name.clone()),
        primitives: vec![Primitive {
            attributes,
            extensions: None,
            extras: Default::default(),
            indices: Some(indices),
            material: None,
            mode: Valid(Mode::Triangles),
            targets: Some(targets),
        }],
        weights: Some(vec![0.0; n]),
    });
    let node = enc.root.push(Node {
        mesh: Some(mesh),
        name: Some(options.name.clone()),
        ..Node::default()
    });
    let scene = enc.root.push(Scene {
        extensions: None,
        extras: Default::default(),
        name: Some(options.name.clone()),
        nodes: vec![node],
    });
    enc.root.scene = Some(scene);
    let sampler = Sampler {
        extensions: None,
        extras: Default::default(),
        input,
        interpolation: Valid(Interpolation::Linear),
        output,
    };
    enc.root.push(Animation {
        extensions: None,
        extras: Default::default(),
        channels: vec![Channel {
            sampler: Index::new(0),
            target: Target {
                extensions: None,
                extras: Default::default(),
                node,
                path: Valid(Property::MorphTargetWeights),
            },
            extensions: None,
            extras: Default::default(),
        }],
        name: Some(options.name.clone()),
        samplers: vec![sampler],
    });
    pad4(&mut enc.bin, 0);
    enc.root.push(Buffer {
        byte_length: enc.bin.len().into(),
        name: None,
        uri: None,
        extensions: None,
        extras: Default::default(),
    });

    // gltf-json is built without its `extras` feature, so the target names are added to the
    // serialized tree.
    let mut json = gltf::json::serialize::to_value(&enc.root)
        .map_err(|e| export_error(destination, "JSON", format!("serialization failed: {e}")))?;
    if let Some(mesh) = json
        .get_mut("meshes")
        .and_then(|m| m.get_mut(0))
        .and_then(Value::as_object_mut)
    {
        let names: Vec<Value> = frames.iter().map(|f| Value::from(f.name())).collect();
        let extras: Value = [("targetNames", Value::from(names))].into_iter().collect();
        mesh.insert("extras".to_owned(), extras);
    }
    Ok(Encoded { json, bin: enc.bin })
}

/// `N` keyframe times `k / rate` in f32, checked to be finite and strictly increasing.
fn keyframe_times(n: usize, rate: f64) -> Result<Vec<f32>> {
    let times: Vec<f32> = (0..n).map(|k| (k as f64 / rate) as f32).collect();
    for (k, pair) in times.windows(2).enumerate() {
        if !(pair[1].is_finite() && pair[1] > pair[0]) {
            return Err(GeomError::InvalidArgument {
                name: "frame_rate",
                message: format!(
                    "at {rate} frames per second frame {} falls at {} s, which as a 32-bit float \
                     is not after frame {k} at {} s; use a frame rate between about 1e-30 and 1e30",
                    k + 1,
                    (k + 1) as f64 / rate,
                    k as f64 / rate
                ),
            });
        }
    }
    Ok(times)
}

/// Bytes of the binary buffer, checked against the 4 GiB a GLB can address before anything is
/// allocated.
fn buffer_size(destination: &str, base: &TriMesh, n: usize, morph_normals: bool) -> Result<usize> {
    let vec3s = base.vertex_count().checked_mul(12);
    let per_frame = vec3s.and_then(|b| b.checked_mul(1 + usize::from(morph_normals)));
    let weights = n.checked_mul(n).and_then(|w| w.checked_mul(4));
    let size = vec3s
        .and_then(|b| b.checked_mul(2))
        .and_then(|b| b.checked_add(base.face_count().checked_mul(12)?))
        .and_then(|b| b.checked_add(per_frame?.checked_mul(n)?))
        .and_then(|b| b.checked_add(n.checked_mul(4)?))
        .and_then(|b| b.checked_add(weights?));
    match size {
        Some(size) if size <= u32::MAX as usize => Ok(size),
        _ => {
            let weights = match weights {
                Some(w) => format!("{w} bytes"),
                None => "more than the address space".to_owned(),
            };
            Err(export_error(
                destination,
                "binary buffer",
                format!(
                    "{} vertices and {n} frames need more than the 4 GiB a GLB can address (the \
                     {n} by {n} animation weights alone take {weights}); export fewer frames per \
                     file{}",
                    base.vertex_count(),
                    if morph_normals {
                        ", a coarser mesh or no morph normals"
                    } else {
                        " or a coarser mesh"
                    }
                ),
            ))
        }
    }
}

/// `p` in f32, or an error naming the element when a coordinate overflows f32.
fn to_f32(
    destination: &str,
    p: DVec3,
    element: impl FnOnce() -> String,
    what: &str,
) -> Result<[f32; 3]> {
    let q: [f32; 3] = p.as_vec3().into();
    match (0..3).find(|&axis| !q[axis].is_finite()) {
        None => Ok(q),
        Some(axis) => Err(export_error(
            destination,
            element(),
            format!(
                "the {what} {:e} on axis {} does not fit in the 32-bit floats glTF stores \
                 (largest about 3.4e38); scale the sequence down, for example into the unit cube \
                 with UnitCubeTransform, before exporting",
                p[axis],
                ["x", "y", "z"][axis]
            ),
        )),
    }
}

/// `N  #V by 3` area-weighted unit vertex normals: the normalized sum of the adjacent faces'
/// `(v1 − v0) × (v2 − v0)` (libigl's area weighting); `fallback(v)` where that sum vanishes
/// (unreferenced vertices, fans of degenerate faces).
fn vertex_normals(mesh: &TriMesh, fallback: impl Fn(usize) -> DVec3) -> Vec<DVec3> {
    let mut sums = vec![DVec3::ZERO; mesh.vertex_count()];
    for f in 0..mesh.face_count() {
        let [a, b, c] = mesh.triangle(f);
        let n = (b - a).cross(c - a);
        for &v in &mesh.faces()[f] {
            sums[v as usize] += n;
        }
    }
    sums.iter()
        .enumerate()
        .map(|(v, s)| s.try_normalize().unwrap_or_else(|| fallback(v)))
        .collect()
}

/// The JSON under construction and the binary buffer its views point into.
struct Encoder {
    root: Root,
    bin: Vec<u8>,
}

impl Encoder {
    /// A view over the bytes appended since `start` (a multiple of 4).
    fn view(&mut self, start: usize, target: Option<buffer::Target>) -> Index<View> {
        let byte_length = self.bin.len() - start;
        self.root.push(View {
            buffer: Index::new(0),
            byte_length: byte_length.into(),
            byte_offset: Some(start.into()),
            byte_stride: None,
            name: None,
            target: target.map(Valid),
            extensions: None,
            extras: Default::default(),
        })
    }

    fn accessor(
        &mut self,
        view: Index<View>,
        count: usize,
        component: ComponentType,
        type_: Type,
        bounds: Option<(Value, Value)>,
    ) -> Index<Accessor> {
        let (min, max) = bounds.unzip();
        self.root.push(Accessor {
            buffer_view: Some(view),
            byte_offset: None,
            count: count.into(),
            component_type: Valid(GenericComponentType(component)),
            extensions: None,
            extras: Default::default(),
            type_: Valid(type_),
            min,
            max,
            name: None,
            normalized: false,
            sparse: None,
        })
    }

    /// A `VEC3` f32 vertex attribute accessor, with `min`/`max` when `bounds`.
    fn vec3(
        &mut self,
        values: &[[f32; 3]],
        bounds: bool,
        vertex_attribute: bool,
    ) -> Index<Accessor> {
        let start = self.bin.len();
        let mut lo = [f32::INFINITY; 3];
        let mut hi = [f32::NEG_INFINITY; 3];
        for v in values {
            for axis in 0..3 {
                self.bin.extend_from_slice(&v[axis].to_le_bytes());
                lo[axis] = lo[axis].min(v[axis]);
                hi[axis] = hi[axis].max(v[axis]);
            }
        }
        let target = vertex_attribute.then_some(buffer::Target::ArrayBuffer);
        let view = self.view(start, target);
        let bounds = bounds.then(|| (Value::from(lo.to_vec()), Value::from(hi.to_vec())));
        self.accessor(view, values.len(), ComponentType::F32, Type::Vec3, bounds)
    }

    /// The `3#F` u32 index accessor.
    fn indices(&mut self, faces: &[[u32; 3]]) -> Index<Accessor> {
        let start = self.bin.len();
        for i in faces.iter().flatten() {
            self.bin.extend_from_slice(&i.to_le_bytes());
        }
        let view = self.view(start, Some(buffer::Target::ElementArrayBuffer));
        self.accessor(
            view,
            3 * faces.len(),
            ComponentType::U32,
            Type::Scalar,
            None,
        )
    }

    /// A `SCALAR` f32 accessor without bounds.
    fn scalars(&mut self, values: &[f32]) -> Index<Accessor> {
        let start = self.bin.len();
        for v in values {
            self.bin.extend_from_slice(&v.to_le_bytes());
        }
        let view = self.view(start, None);
        self.accessor(view, values.len(), ComponentType::F32, Type::Scalar, None)
    }

    /// The increasing keyframe times, with the `min`/`max` an animation input requires.
    fn times(&mut self, times: &[f32]) -> Index<Accessor> {
        let accessor = self.scalars(times);
        let first = times.first().copied().unwrap_or(0.0);
        let last = times.last().copied().unwrap_or(0.0);
        if let Some(a) = self.root.accessors.get_mut(accessor.value()) {
            a.min = Some(Value::from(vec![first]));
            a.max = Some(Value::from(vec![last]));
        }
        accessor
    }
}
