//! glTF 2.0 reading (`.gltf` with external or `data:` buffers, and `.glb`): the scene's triangle
//! mesh at rest and, for skinned and animated assets, the mesh at any time of any clip.
//!
//! Every mesh is welded by exact rest position (exporters split vertices along UV and normal
//! seams), with one weld map computed from the rest pose and reused for every frame, so the rest
//! mesh and all frames of all clips share one [`FaceList`](npr_geom::FaceList).
//!
//! Supported: triangle, strip and fan primitives; node hierarchies with TRS or matrix transforms;
//! skins with any number of `JOINTS_n`/`WEIGHTS_n` sets; LINEAR, STEP and CUBICSPLINE
//! translation, rotation and scale channels; quantized (normalized integer) attributes. Not
//! supported (rejected with an error naming the element): point and line primitives, sparse
//! accessors, accessors without a bufferView, required extensions other than material, texture,
//! light and quantization ones (mesh compression, instancing). Morph targets and their weight
//! channels are ignored.
//!
//! Writing: [`write_morph_animation`] exports a motion sequence (a base mesh and frames sharing
//! its face list) as morph targets animated by a `weights` channel.

mod accessor;
mod animation;
mod export;
mod skin;

pub use self::export::{
    MorphExportOptions, morph_animation_glb, morph_animation_gltf, write_morph_animation,
};

use std::collections::HashMap;
use std::path::{Path, PathBuf};

use glam::{DAffine3, DMat4, DQuat, DVec3};
use gltf::accessor::Dimensions;
use gltf::json::validation::Checked;
use gltf::mesh::Mode;
use gltf::scene::Transform;

use self::animation::Clip;
use self::skin::Skin;
use crate::skinning::{SkinWeights, linear_blend_skinning};
use npr_geom::{GeomError, Result, TriMesh};

/// One animation clip of a [`GltfAsset`].
#[derive(Clone, Debug, PartialEq)]
pub struct ClipInfo {
    /// The animation's name, or `"clip N"` (N = `index`) when it has none.
    pub name: String,
    /// Latest keyframe time in seconds; the clip is evaluated over `[0, duration]`.
    pub duration: f64,
    /// Index of the animation in the file, the `clip` argument of
    /// [`GltfAsset::skinned_mesh_at`].
    pub index: usize,
}

/// A loaded glTF asset: the default scene's triangle mesh, its skins and its animation clips.
///
/// Everything is decoded and checked by [`GltfAsset::open`], so a file that opens yields meshes
/// at any time of any clip.
///
/// - [`static_mesh`](Self::static_mesh) and [`rest_mesh`](Self::rest_mesh): `V  #V by 3` rest
///   positions, `F  #F by 3` welded faces
/// - [`skinned_mesh_at`](Self::skinned_mesh_at): `V  #V by 3` positions at a time of a clip, the
///   same vertex order and the same shared face list
#[derive(Debug)]
pub struct GltfAsset {
    path: PathBuf,
    rig: Rig,
    clips: Vec<Clip>,
    /// `#V by 3` positions of the welded vertices in their meshes, before any node or skin.
    locals: Vec<DVec3>,
    /// What moves each welded vertex, over the bones of [`Rig::bone_transforms`]: one node
    /// (weight 1) for a vertex that is not skinned, its skin's joints otherwise.
    weights: SkinWeights,
    rest: TriMesh,
}

/// The node hierarchy and skins: everything that turns node transforms into vertex positions.
#[derive(Debug)]
struct Rig {
    /// Local transform of every node in the file, as stored (the rest pose).
    nodes: Vec<Local>,
    parents: Vec<Option<usize>>,
    /// Every node, each after its parent.
    order: Vec<usize>,
    skins: Vec<Skin>,
}

/// Error context: the file being read.
#[derive(Clone, Copy)]
struct Ctx<'a> {
    path: &'a Path,
}

impl Ctx<'_> {
    fn err(self, element: impl Into<String>, message: impl Into<String>) -> GeomError {
        GeomError::Gltf {
            path: self.path.to_path_buf(),
            element: element.into(),
            message: message.into(),
        }
    }
}

/// A node's local transform.
#[derive(Clone, Copy, Debug)]
enum Local {
    Matrix(DMat4),
    Trs {
        translation: DVec3,
        rotation: DQuat,
        scale: DVec3,
    },
}

impl Local {
    fn matrix(&self) -> DMat4 {
        match *self {
            Local::Matrix(m) => m,
            Local::Trs {
                translation,
                rotation,
                scale,
            } => DMat4::from_scale_rotation_translation(scale, rotation, translation),
        }
    }
}

impl GltfAsset {
    /// Reads a `.gltf` or `.glb` file and its buffers and decodes the default scene (scene 0 when
    /// the file names none), its skins and its animations.
    ///
    /// Fails with [`GeomError::Io`] when the file cannot be read and [`GeomError::Gltf`], naming
    /// the file and the element, for any malformed or unsupported content: a truncated GLB or
    /// buffer, an accessor or bufferView past the end of its data, a primitive without `POSITION`,
    /// a point or line primitive, joint indices beyond the skin, a cyclic node hierarchy, …
    pub fn open(path: impl AsRef<Path>) -> Result<Self> {
        let path = path.as_ref();
        let ctx = Ctx { path };
        let bytes = std::fs::read(path).map_err(|source| GeomError::Io {
            path: path.to_path_buf(),
            source,
        })?;
        let glb_extension = path
            .extension()
            .is_some_and(|e| e.eq_ignore_ascii_case("glb"));
        let (json, bin) = if bytes.starts_with(b"glTF") || glb_extension {
            accessor::split_glb(ctx, &bytes)?
        } else {
            (&bytes[..], None)
        };
        let document = parse_document(ctx, json)?;
        let dir = path.parent().unwrap_or(Path::new("."));
        let buffers = accessor::load_buffers(ctx, &document, bin, dir)?;

        let nodes = document
            .nodes()
            .map(|node| load_local(ctx, &node))
            .collect::<Result<Vec<_>>>()?;
        let (parents, order) = hierarchy(ctx, &document)?;
        let skins = skin::load_skins(ctx, &document, &buffers)?;
        let clips = animation::load_clips(ctx, &document, &buffers, &nodes)?;

        let scene = document
            .default_scene()
            .or_else(|| document.scenes().next())
            .ok_or_else(|| {
                ctx.err(
                    "scenes",
                    "the file has no scene; add a scene listing the mesh nodes",
                )
            })?;
        let rig = Rig {
            nodes,
            parents,
            order,
            skins,
        };
        let geometry = gather(ctx, &document, &buffers, &rig, &scene)?;
        if geometry.triangles.is_empty() {
            return Err(ctx.err(
                format!("scene {}", scene.index()),
                "the scene contains no triangles; check that the file has mesh nodes in its default scene",
            ));
        }
        let bones = rig.bone_count();
        let unwelded_weights = SkinWeights::from_rows(bones, geometry.rows)?;
        let rest_transforms = rig.bone_transforms(&rig.world(&rig.nodes));
        let unwelded =
            linear_blend_skinning(&geometry.locals, &unwelded_weights, &rest_transforms)?;
        let (map, representatives) = weld_exact(&unwelded);
        let faces: Vec<[u32; 3]> = geometry
            .triangles
            .iter()
            .map(|t| t.map(|v| map[v as usize]))
            .collect();
        let positions = representatives.iter().map(|&i| unwelded[i]).collect();
        let rest = TriMesh::new(path.display().to_string(), positions, faces)?;
        Ok(GltfAsset {
            path: path.to_path_buf(),
            rig,
            clips,
            locals: representatives
                .iter()
                .map(|&i| geometry.locals[i])
                .collect(),
            weights: SkinWeights::from_rows(
                bones,
                representatives
                    .iter()
                    .map(|&i| unwelded_weights.row(i).to_vec())
                    .collect(),
            )?,
            rest,
        })
    }

    /// The file this asset was read from.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// The scene as stored, without animation: `V  #V by 3` welded positions, `F  #F by 3` faces.
    ///
    /// Every triangle primitive of every mesh instance of the scene, in scene order (depth first,
    /// parents before children), placed by its node's world transform and concatenated, then
    /// welded by exact position (first occurrence kept, in order of first occurrence). Skinned
    /// primitives are placed by their skin at the stored joint transforms, not by their node, as
    /// glTF specifies: a viewer shows them there, and their node transform can differ (it does
    /// in RiggedSimple). This is therefore the same mesh as [`rest_mesh`](Self::rest_mesh),
    /// sharing its face list. Named after the file.
    pub fn static_mesh(&self) -> Result<TriMesh> {
        Ok(self.rest.clone())
    }

    /// The rest (bind) pose: skinned meshes skinned with the nodes' stored transforms and no
    /// animation applied, other meshes placed by their nodes' world transforms.
    ///
    /// `V  #V by 3`, `F  #F by 3`, with the vertex order and the face list `Arc` of every
    /// [`skinned_mesh_at`](Self::skinned_mesh_at) frame. Its welding, computed once from these
    /// positions, is the one applied to every frame. Named after the file.
    pub fn rest_mesh(&self) -> Result<TriMesh> {
        Ok(self.rest.clone())
    }

    /// The animation clips in file order.
    pub fn clips(&self) -> Vec<ClipInfo> {
        self.clips
            .iter()
            .enumerate()
            .map(|(index, clip)| ClipInfo {
                name: clip.name.clone(),
                duration: clip.duration,
                index,
            })
            .collect()
    }

    /// The scene mesh at `time` seconds of clip `clip` (`time` clamped to `[0, duration]`):
    /// `V  #V by 3` positions in the vertex order of [`rest_mesh`](Self::rest_mesh), sharing its
    /// face list.
    ///
    /// Skinned vertices are `Σ_i w_i · globalTransform(joint_i) · inverseBindMatrix_i · v` (the
    /// skinned mesh node's own transform is ignored, as the glTF specification says); other
    /// vertices follow their node's animated world transform. Named
    /// `"<path>#clip=<name>@t=<clamped time>"`.
    ///
    /// Fails with [`GeomError::InvalidArgument`] for a clip index past [`clips`](Self::clips) or a
    /// non-finite time.
    pub fn skinned_mesh_at(&self, clip: usize, time: f64) -> Result<TriMesh> {
        let Some(c) = self.clips.get(clip) else {
            return Err(GeomError::InvalidArgument {
                name: "clip",
                message: format!(
                    "clip {clip} does not exist, {} has {} clip(s)",
                    self.path.display(),
                    self.clips.len()
                ),
            });
        };
        if !time.is_finite() {
            return Err(GeomError::InvalidArgument {
                name: "time",
                message: format!("the time {time} is not finite"),
            });
        }
        let time = time.clamp(0.0, c.duration);
        let mut pose = self.rig.nodes.clone();
        c.apply(&mut pose, time);
        let transforms = self.rig.bone_transforms(&self.rig.world(&pose));
        let positions = linear_blend_skinning(&self.locals, &self.weights, &transforms)?;
        let name = format!("{}#clip={}@t={time}", self.rest.name(), c.name);
        self.rest.with_positions(name, positions)
    }

    /// `frames` meshes of clip `clip` at evenly spaced times from 0 to its duration, both ends
    /// included (a single frame is time 0); see [`skinned_mesh_at`](Self::skinned_mesh_at).
    ///
    /// Fails with [`GeomError::InvalidArgument`] when `frames` is 0 or the clip does not exist.
    pub fn sample_clip(&self, clip: usize, frames: usize) -> Result<Vec<TriMesh>> {
        if frames == 0 {
            return Err(GeomError::InvalidArgument {
                name: "frames",
                message: "at least one frame is needed".to_owned(),
            });
        }
        let duration = self.clips.get(clip).map_or(0.0, |c| c.duration);
        (0..frames)
            .map(|i| {
                let t = match frames {
                    1 => 0.0,
                    _ => duration * i as f64 / (frames - 1) as f64,
                };
                self.skinned_mesh_at(clip, t)
            })
            .collect()
    }
}

impl Rig {
    /// World matrix of every node for the local transforms `pose`.
    fn world(&self, pose: &[Local]) -> Vec<DMat4> {
        let mut world = vec![DMat4::IDENTITY; pose.len()];
        for &n in &self.order {
            let local = pose[n].matrix();
            world[n] = match self.parents[n] {
                Some(p) => world[p] * local,
                None => local,
            };
        }
        world
    }

    /// Bones of the asset's [`SkinWeights`]: every node, then the joints of every skin in skin
    /// order.
    fn bone_count(&self) -> usize {
        self.parents.len() + self.skins.iter().map(Skin::joint_count).sum::<usize>()
    }

    /// The bone of joint 0 of every skin.
    fn skin_offsets(&self) -> Vec<usize> {
        self.skins
            .iter()
            .scan(self.parents.len(), |next, skin| {
                let first = *next;
                *next += skin.joint_count();
                Some(first)
            })
            .collect()
    }

    /// `#B` bone transforms for the node world matrices `world`: each node's world matrix (which
    /// places the vertices of the meshes it instances), then `globalTransform(joint) ·
    /// inverseBindMatrix` of every joint of every skin.
    fn bone_transforms(&self, world: &[DMat4]) -> Vec<DAffine3> {
        world
            .iter()
            .copied()
            .chain(self.skins.iter().flat_map(|s| s.joint_matrices(world)))
            .map(DAffine3::from_mat4)
            .collect()
    }
}

/// Parses and validates the glTF JSON.
fn parse_document(ctx: Ctx<'_>, json: &[u8]) -> Result<gltf::Document> {
    let json = json.strip_prefix(b"\xEF\xBB\xBF").unwrap_or(json);
    let mut root: gltf::json::Root = gltf::json::deserialize::from_slice(json)
        .map_err(|e| ctx.err("JSON", format!("{e}; the file is not valid glTF JSON")))?;
    check_required_extensions(ctx, &mut root)?;
    check_unvalidated(ctx, &root)?;
    gltf::Document::from_json(root).map_err(|e| match e {
        gltf::Error::Validation(errors) => {
            let element = errors
                .first()
                .map_or_else(|| "JSON".to_owned(), |(path, _)| path.to_string());
            let list: Vec<String> = errors
                .iter()
                .map(|(path, error)| format!("{path}: {error}"))
                .collect();
            ctx.err(
                element,
                format!(
                    "invalid glTF ({}); fix the file, for example by re-exporting it",
                    list.join("; ")
                ),
            )
        }
        other => ctx.err("JSON", other.to_string()),
    })
}

/// Extensions that leave geometry, skins and animation alone (materials, textures, lights) or
/// that the accessor decoder handles (quantized attributes).
fn extension_is_harmless(name: &str) -> bool {
    [
        "KHR_materials_",
        "KHR_texture_",
        "EXT_texture_",
        "MSFT_texture_",
    ]
    .iter()
    .any(|prefix| name.starts_with(prefix))
        || matches!(name, "KHR_lights_punctual" | "KHR_mesh_quantization")
}

/// Rejects files that require an extension changing how geometry is stored (compression,
/// instancing, …) and drops the harmless ones from `extensionsRequired`, which gltf-json would
/// otherwise reject because this build enables none of its extension features.
fn check_required_extensions(ctx: Ctx<'_>, root: &mut gltf::json::Root) -> Result<()> {
    if let Some(name) = root
        .extensions_required
        .iter()
        .find(|name| !extension_is_harmless(name))
    {
        return Err(ctx.err(
            "extensionsRequired",
            format!(
                "the file requires the extension {name}, which npr cannot read; export the file without it (for example without mesh compression)"
            ),
        ));
    }
    root.extensions_required.clear();
    Ok(())
}

/// Checks the references that gltf-json 1.4.1 leaves unchecked but the `gltf` wrappers unwrap:
/// its validation indexes the POSITION accessor unchecked, and it never validates animation
/// channel targets.
fn check_unvalidated(ctx: Ctx<'_>, root: &gltf::json::Root) -> Result<()> {
    for (m, mesh) in root.meshes.iter().enumerate() {
        for (p, primitive) in mesh.primitives.iter().enumerate() {
            let position = primitive
                .attributes
                .get(&Checked::Valid(gltf::Semantic::Positions));
            if let Some(index) = position.filter(|i| i.value() >= root.accessors.len()) {
                return Err(ctx.err(
                    format!("mesh {m} primitive {p} attribute POSITION"),
                    format!(
                        "refers to accessor {} but the file has {} accessors; the file is corrupted",
                        index.value(),
                        root.accessors.len()
                    ),
                ));
            }
        }
    }
    for (a, animation) in root.animations.iter().enumerate() {
        for (c, channel) in animation.channels.iter().enumerate() {
            let element = || match &animation.name {
                Some(name) => format!("animation '{name}' channel {c} target"),
                None => format!("animation {a} channel {c} target"),
            };
            let node = channel.target.node.value();
            if node >= root.nodes.len() {
                return Err(ctx.err(
                    element(),
                    format!(
                        "refers to node {node} but the file has {} nodes; the file is corrupted",
                        root.nodes.len()
                    ),
                ));
            }
            if let Checked::Invalid = channel.target.path {
                return Err(ctx.err(
                    element(),
                    "the path is not translation, rotation, scale or weights; the file is corrupted",
                ));
            }
        }
    }
    Ok(())
}

/// A node's stored transform, checked for finite values and a usable rotation.
fn load_local(ctx: Ctx<'_>, node: &gltf::Node<'_>) -> Result<Local> {
    let element = || format!("node {}", node.index());
    let local = match node.transform() {
        Transform::Matrix { matrix } => {
            Local::Matrix(DMat4::from_cols_array_2d(&matrix.map(|c| c.map(f64::from))))
        }
        Transform::Decomposed {
            translation,
            rotation,
            scale,
        } => {
            let rotation = DQuat::from_array(rotation.map(f64::from));
            if rotation.length() == 0.0 {
                return Err(ctx.err(
                    element(),
                    "the rotation is the zero quaternion; use a unit quaternion",
                ));
            }
            Local::Trs {
                translation: DVec3::from_array(translation.map(f64::from)),
                // Exporters write f32 quaternions that are unit only to about 1e-7.
                rotation: rotation.normalize(),
                scale: DVec3::from_array(scale.map(f64::from)),
            }
        }
    };
    if !local.matrix().is_finite() {
        return Err(ctx.err(
            element(),
            "the transform has a non-finite value; fix the node's transform",
        ));
    }
    Ok(local)
}

/// The parent of every node and all nodes ordered parents first; fails on a node with two
/// parents or on a cycle.
fn hierarchy(ctx: Ctx<'_>, document: &gltf::Document) -> Result<(Vec<Option<usize>>, Vec<usize>)> {
    let n = document.nodes().len();
    let mut parents: Vec<Option<usize>> = vec![None; n];
    let mut children: Vec<Vec<usize>> = vec![Vec::new(); n];
    for node in document.nodes() {
        for child in node.children() {
            let c = child.index();
            if let Some(first) = parents[c] {
                return Err(ctx.err(
                    format!("node {c}"),
                    format!(
                        "the node is a child of node {first} and of node {}; a glTF node has at most one parent",
                        node.index()
                    ),
                ));
            }
            parents[c] = Some(node.index());
            children[node.index()].push(c);
        }
    }
    // With one parent per node, every node not reachable from a root lies on a cycle.
    let mut order = Vec::with_capacity(n);
    let mut stack: Vec<usize> = (0..n).rev().filter(|&i| parents[i].is_none()).collect();
    while let Some(i) = stack.pop() {
        order.push(i);
        stack.extend(children[i].iter().rev());
    }
    if order.len() < n {
        let mut reached = vec![false; n];
        order.iter().for_each(|&i| reached[i] = true);
        let on_cycle = reached.iter().position(|&r| !r).unwrap_or_default();
        return Err(ctx.err(
            format!("node {on_cycle}"),
            "the node is its own ancestor (the node hierarchy has a cycle); fix the children lists",
        ));
    }
    Ok((parents, order))
}

/// The unwelded scene mesh.
struct Geometry {
    /// Every vertex's position in its mesh.
    locals: Vec<DVec3>,
    /// Every vertex's `(bone, weight)` pairs over the bones of [`Rig::bone_transforms`].
    rows: Vec<Vec<(u32, f64)>>,
    triangles: Vec<[u32; 3]>,
}

/// Decodes every primitive of every mesh instance of `scene`, depth first.
fn gather(
    ctx: Ctx<'_>,
    document: &gltf::Document,
    buffers: &[Vec<u8>],
    rig: &Rig,
    scene: &gltf::Scene<'_>,
) -> Result<Geometry> {
    let mut geometry = Geometry {
        locals: Vec::new(),
        rows: Vec::new(),
        triangles: Vec::new(),
    };
    let skin_offsets = rig.skin_offsets();
    let nodes: Vec<gltf::Node<'_>> = document.nodes().collect();
    let mut stack: Vec<usize> = scene.nodes().map(|n| n.index()).collect();
    stack.reverse();
    while let Some(i) = stack.pop() {
        let node = &nodes[i];
        stack.extend(
            node.children()
                .map(|c| c.index())
                .collect::<Vec<_>>()
                .into_iter()
                .rev(),
        );
        let Some(mesh) = node.mesh() else { continue };
        let skin = node
            .skin()
            .map(|s| (&rig.skins[s.index()], skin_offsets[s.index()]));
        for primitive in mesh.primitives() {
            let element = format!("mesh {} primitive {}", mesh.index(), primitive.index());
            add_primitive(ctx, buffers, &primitive, &element, i, skin, &mut geometry)?;
        }
    }
    Ok(geometry)
}

#[allow(clippy::too_many_arguments)]
fn add_primitive(
    ctx: Ctx<'_>,
    buffers: &[Vec<u8>],
    primitive: &gltf::Primitive<'_>,
    element: &str,
    node: usize,
    skin: Option<(&Skin, usize)>,
    geometry: &mut Geometry,
) -> Result<()> {
    let mode = primitive.mode();
    if !matches!(
        mode,
        Mode::Triangles | Mode::TriangleStrip | Mode::TriangleFan
    ) {
        return Err(ctx.err(
            element,
            format!("the primitive mode is {mode:?}; only triangle meshes can be read, remove point and line primitives"),
        ));
    }
    let position_element = format!("{element} attribute POSITION");
    let accessor = primitive.get(&gltf::Semantic::Positions).ok_or_else(|| {
        ctx.err(
            &position_element,
            "the primitive has no POSITION attribute; every primitive needs vertex positions",
        )
    })?;
    let local: Vec<DVec3> =
        accessor::read_f64(ctx, buffers, &accessor, &position_element, Dimensions::Vec3)?
            .chunks_exact(3)
            .map(DVec3::from_slice)
            .collect();
    let n = local.len();
    let base = geometry.locals.len();
    if u32::try_from(base + n).is_err() {
        return Err(ctx.err(
            element,
            "the scene has more vertices than 32-bit indices can address; split the file",
        ));
    }

    let indices = match primitive.indices() {
        Some(accessor) => {
            let index_element = format!("{element} indices");
            let indices =
                accessor::read_u32(ctx, buffers, &accessor, &index_element, Dimensions::Scalar)?;
            if let Some(k) = indices.iter().position(|&i| i as usize >= n) {
                return Err(ctx.err(
                    index_element,
                    format!(
                        "index {k} is {} but the primitive has {n} vertices; the file is corrupted",
                        indices[k]
                    ),
                ));
            }
            indices
        }
        // Checked above: n fits in u32.
        None => (0..n as u32).collect(),
    };
    let triangles = triangulate(mode, &indices).ok_or_else(|| {
        ctx.err(
            element,
            format!(
                "{} indices do not form whole triangles in mode {mode:?}; the file is corrupted",
                indices.len()
            ),
        )
    })?;
    // Checked above: every index is below base + n, which fits in u32.
    let base32 = base as u32;
    geometry
        .triangles
        .extend(triangles.iter().map(|t| t.map(|v| base32 + v)));

    match skin {
        // A vertex outside any skin follows the node that instances its mesh.
        None => geometry
            .rows
            .extend((0..n).map(|_| vec![(node as u32, 1.0)])),
        Some((skin, first_bone)) => {
            let influences =
                skin::read_influences(ctx, buffers, primitive, element, n, skin.joint_count())?;
            geometry
                .rows
                .extend(influences.ranges.iter().map(|&(start, len)| {
                    influences.pairs[start..start + len]
                        .iter()
                        .map(|&(joint, w)| (first_bone as u32 + joint, w))
                        .collect()
                }));
        }
    }
    geometry.locals.extend(local);
    Ok(())
}

/// Triangles of a triangle, strip or fan index list (strip winding alternates as the
/// specification defines); `None` when the count does not make whole triangles.
fn triangulate(mode: Mode, indices: &[u32]) -> Option<Vec<[u32; 3]>> {
    match mode {
        Mode::Triangles if indices.len().is_multiple_of(3) => Some(
            indices
                .chunks_exact(3)
                .map(|t| [t[0], t[1], t[2]])
                .collect(),
        ),
        Mode::TriangleStrip if indices.len() >= 3 => Some(
            (0..indices.len() - 2)
                .map(|i| match i % 2 {
                    0 => [indices[i], indices[i + 1], indices[i + 2]],
                    _ => [indices[i + 1], indices[i], indices[i + 2]],
                })
                .collect(),
        ),
        Mode::TriangleFan if indices.len() >= 3 => Some(
            (1..indices.len() - 1)
                .map(|i| [indices[i], indices[i + 1], indices[0]])
                .collect(),
        ),
        Mode::TriangleStrip | Mode::TriangleFan if indices.is_empty() => Some(Vec::new()),
        _ => None,
    }
}

/// Welds vertices at bitwise-equal positions (`-0.0` equals `0.0`): the new index of every
/// vertex and, per welded vertex in order of first occurrence, the first vertex at its position.
///
/// The caller guarantees fewer than `u32::MAX` vertices.
fn weld_exact(positions: &[DVec3]) -> (Vec<u32>, Vec<usize>) {
    let mut first: HashMap<[u64; 3], u32> = HashMap::with_capacity(positions.len());
    let mut map = Vec::with_capacity(positions.len());
    let mut representatives = Vec::new();
    for (i, p) in positions.iter().enumerate() {
        let key = p.to_array().map(|c| if c == 0.0 { 0 } else { c.to_bits() });
        let next = representatives.len() as u32;
        let id = *first.entry(key).or_insert_with(|| {
            representatives.push(i);
            next
        });
        map.push(id);
    }
    (map, representatives)
}

#[cfg(test)]
mod tests {
    use std::sync::Arc;
    use std::sync::atomic::{AtomicUsize, Ordering};

    use base64::Engine as _;

    use super::*;

    /// Builds a glTF JSON document whose single buffer is a base64 `data:` URI.
    #[derive(Default)]
    struct Builder {
        bin: Vec<u8>,
        views: Vec<String>,
        accessors: Vec<String>,
    }

    impl Builder {
        /// Appends `bytes` as a new bufferView and an accessor over it; returns the accessor index.
        fn add(
            &mut self,
            bytes: &[u8],
            component_type: u32,
            count: usize,
            ty: &str,
            extra: &str,
        ) -> usize {
            while !self.bin.len().is_multiple_of(4) {
                self.bin.push(0);
            }
            let offset = self.bin.len();
            self.bin.extend_from_slice(bytes);
            self.views.push(format!(
                r#"{{"buffer":0,"byteOffset":{offset},"byteLength":{}}}"#,
                bytes.len()
            ));
            self.accessors.push(format!(
                r#"{{"bufferView":{},"componentType":{component_type},"count":{count},"type":"{ty}"{extra}}}"#,
                self.views.len() - 1
            ));
            self.accessors.len() - 1
        }

        fn floats(&mut self, values: &[f32], ty: &str, width: usize) -> usize {
            let bytes: Vec<u8> = values.iter().flat_map(|v| v.to_le_bytes()).collect();
            self.add(&bytes, 5126, values.len() / width, ty, "")
        }

        fn positions(&mut self, values: &[f32]) -> usize {
            let bytes: Vec<u8> = values.iter().flat_map(|v| v.to_le_bytes()).collect();
            self.add(
                &bytes,
                5126,
                values.len() / 3,
                "VEC3",
                r#","min":[-9,-9,-9],"max":[9,9,9]"#,
            )
        }

        /// The whole document; `rest` holds the remaining top-level members.
        fn json(&self, rest: &str) -> String {
            let uri = base64::engine::general_purpose::STANDARD.encode(&self.bin);
            format!(
                r#"{{"asset":{{"version":"2.0"}},"buffers":[{{"byteLength":{},"uri":"data:application/octet-stream;base64,{uri}"}}],"bufferViews":[{}],"accessors":[{}],{rest}}}"#,
                self.bin.len(),
                self.views.join(","),
                self.accessors.join(",")
            )
        }
    }

    /// A file in its own temporary folder, removed with the folder on drop.
    struct Temp(PathBuf);

    impl std::ops::Deref for Temp {
        type Target = Path;
        fn deref(&self) -> &Path {
            &self.0
        }
    }

    impl AsRef<Path> for Temp {
        fn as_ref(&self) -> &Path {
            &self.0
        }
    }

    impl Drop for Temp {
        fn drop(&mut self) {
            if let Some(dir) = self.0.parent() {
                // Best effort: a leftover temporary folder is harmless.
                let _ = std::fs::remove_dir_all(dir);
            }
        }
    }

    fn write_temp(name: &str, bytes: &[u8]) -> Temp {
        static COUNTER: AtomicUsize = AtomicUsize::new(0);
        let dir = std::env::temp_dir().join(format!(
            "npr-gltf-unit-{}-{}",
            std::process::id(),
            COUNTER.fetch_add(1, Ordering::Relaxed)
        ));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join(name);
        std::fs::write(&path, bytes).unwrap();
        Temp(path)
    }

    fn gltf_error(result: Result<GltfAsset>) -> (String, String) {
        match result {
            Err(GeomError::Gltf {
                element, message, ..
            }) => (element, message),
            other => panic!("expected a glTF error, got {other:?}"),
        }
    }

    /// Two joints (root at the origin, tip one unit up), a mesh node whose own offset skinning
    /// must ignore, and five vertices of which two duplicate others (one as -0.0).
    fn two_bone(weights: &[u8; 20], joints: &[u8; 20]) -> String {
        let mut b = Builder::default();
        let pos = b.positions(&[0., 0., 0., 1., 0., 0., 0., 1., 0., 1., 0., 0., -0., 1., 0.]);
        let idx = b.add(
            &[0u16, 1, 2, 3, 4, 0].map(u16::to_le_bytes).concat(),
            5123,
            6,
            "SCALAR",
            "",
        );
        let jnt = b.add(joints, 5121, 5, "VEC4", "");
        let wgt = b.add(weights, 5121, 5, "VEC4", r#","normalized":true"#);
        let mut ibm = DMat4::IDENTITY.to_cols_array().map(|v| v as f32).to_vec();
        ibm.extend(
            DMat4::from_translation(-DVec3::Y)
                .to_cols_array()
                .map(|v| v as f32),
        );
        let ibm = b.floats(&ibm, "MAT4", 16);
        let t0 = b.floats(&[0., 1.], "SCALAR", 1);
        let v0 = b.floats(&[0., 1., 0., 2., 1., 0.], "VEC3", 3);
        let t1 = b.floats(&[0., 2.], "SCALAR", 1);
        let v1 = b.floats(&[1., 1., 1., 2., 2., 2.], "VEC3", 3);
        b.json(&format!(
            r#""scene":0,"scenes":[{{"nodes":[0,2]}}],
            "nodes":[{{"name":"root","children":[1]}},{{"name":"tip","translation":[0,1,0]}},
                     {{"mesh":0,"skin":0,"translation":[5,5,5]}}],
            "meshes":[{{"primitives":[{{"attributes":{{"POSITION":{pos},"JOINTS_0":{jnt},"WEIGHTS_0":{wgt}}},"indices":{idx}}}]}}],
            "skins":[{{"joints":[0,1],"inverseBindMatrices":{ibm}}}],
            "animations":[
              {{"name":"Bend","channels":[{{"sampler":0,"target":{{"node":1,"path":"translation"}}}}],
                "samplers":[{{"input":{t0},"output":{v0}}}]}},
              {{"channels":[{{"sampler":0,"target":{{"node":0,"path":"scale"}}}}],
                "samplers":[{{"input":{t1},"output":{v1},"interpolation":"STEP"}}]}}]"#
        ))
    }

    /// Vertex 0 and 3 on the root, 2 and 4 on the tip, 1 and 3 half and half (weights that
    /// sum to 200/255 and need renormalizing).
    const WEIGHTS: [u8; 20] = [
        255, 0, 0, 0, 100, 100, 0, 0, 0, 255, 0, 0, 100, 100, 0, 0, 0, 255, 0, 0,
    ];
    const JOINTS: [u8; 20] = [0, 1, 0, 0, 0, 1, 0, 0, 0, 1, 0, 0, 0, 1, 0, 0, 0, 1, 0, 0];

    fn close(a: DVec3, b: DVec3) -> bool {
        (a - b).length() < 1e-6
    }

    #[test]
    fn skins_welds_and_animates_a_two_bone_asset() {
        let path = write_temp("two_bone.gltf", two_bone(&WEIGHTS, &JOINTS).as_bytes());
        let asset = GltfAsset::open(&path).unwrap();

        let rest = asset.rest_mesh().unwrap();
        assert_eq!(rest.name(), path.display().to_string());
        assert_eq!(
            rest.vertex_count(),
            3,
            "the duplicates of vertices 1 and 2 are welded"
        );
        assert_eq!(rest.faces(), &[[0, 1, 2], [1, 2, 0]]);
        // The mesh node's (5, 5, 5) offset is ignored and the bind pose reproduces the input.
        let expected = [DVec3::ZERO, DVec3::X, DVec3::Y];
        assert!(
            rest.positions()
                .iter()
                .zip(&expected)
                .all(|(&a, &b)| close(a, b))
        );
        let stat = asset.static_mesh().unwrap();
        assert_eq!(stat.positions(), rest.positions());

        // Every vertex is skinned (no weight on a node's own bone) with weights summing to 1.
        let nodes = asset.rig.parents.len() as u32;
        assert!(
            (0..asset.weights.vertex_count()).all(|v| asset
                .weights
                .row(v)
                .iter()
                .all(|&(bone, _)| bone >= nodes))
        );
        let sums = asset.weights.row_sums();
        assert!(sums.iter().all(|s| (s - 1.0).abs() < 1e-15), "{sums:?}");

        assert_eq!(
            asset.clips(),
            [
                ClipInfo {
                    name: "Bend".into(),
                    duration: 1.0,
                    index: 0
                },
                ClipInfo {
                    name: "clip 1".into(),
                    duration: 2.0,
                    index: 1
                },
            ]
        );
        // The tip moves by (1, 0, 0) at t = 0.5: full weight follows, half weight half.
        let bent = asset.skinned_mesh_at(0, 0.5).unwrap();
        assert!(Arc::ptr_eq(bent.face_list(), rest.face_list()));
        assert_eq!(bent.name(), format!("{}#clip=Bend@t=0.5", path.display()));
        let expected = [
            DVec3::ZERO,
            DVec3::new(1.5, 0.0, 0.0),
            DVec3::new(1.0, 1.0, 0.0),
        ];
        assert!(
            bent.positions()
                .iter()
                .zip(&expected)
                .all(|(&a, &b)| close(a, b)),
            "{:?}",
            bent.positions()
        );
        // Past the end the clip holds its last keyframe.
        let late = asset.skinned_mesh_at(0, 7.0).unwrap();
        assert!(late.name().ends_with("@t=1"));
        assert!(close(late.positions()[2], DVec3::new(2.0, 1.0, 0.0)));

        // STEP scale: unchanged until the last key, then everything doubles.
        let frames = asset.sample_clip(1, 3).unwrap();
        assert!(
            frames[1]
                .positions()
                .iter()
                .zip(rest.positions())
                .all(|(&a, &b)| close(a, b))
        );
        assert!(
            frames[2]
                .positions()
                .iter()
                .zip(rest.positions())
                .all(|(&a, &b)| close(a, 2.0 * b))
        );
        assert_eq!(
            asset.sample_clip(1, 1).unwrap()[0].name(),
            format!("{}#clip=clip 1@t=0", path.display())
        );

        assert!(matches!(
            asset.skinned_mesh_at(2, 0.0),
            Err(GeomError::InvalidArgument { name: "clip", .. })
        ));
        assert!(matches!(
            asset.skinned_mesh_at(0, f64::NAN),
            Err(GeomError::InvalidArgument { name: "time", .. })
        ));
        assert!(matches!(
            asset.sample_clip(0, 0),
            Err(GeomError::InvalidArgument { name: "frames", .. })
        ));
    }

    #[test]
    fn rejects_bad_skin_data() {
        let mut joints = JOINTS;
        joints[9] = 7;
        let path = write_temp("bad_joint.gltf", two_bone(&WEIGHTS, &joints).as_bytes());
        let (element, message) = gltf_error(GltfAsset::open(&path));
        assert_eq!(element, "mesh 0 primitive 0 attribute JOINTS_0");
        assert!(
            message.contains("vertex 2 refers to joint 7 but the skin has 2 joints"),
            "{message}"
        );

        // A garbage joint index under a zero weight is harmless.
        let mut joints = JOINTS;
        joints[11] = 200;
        GltfAsset::open(write_temp(
            "pad.gltf",
            two_bone(&WEIGHTS, &joints).as_bytes(),
        ))
        .unwrap();

        let mut weights = WEIGHTS;
        weights[0] = 0;
        let path = write_temp("no_weight.gltf", two_bone(&weights, &JOINTS).as_bytes());
        let (element, message) = gltf_error(GltfAsset::open(&path));
        assert_eq!(element, "mesh 0 primitive 0 attribute WEIGHTS_0");
        assert!(
            message.contains("vertex 0 has no positive weight"),
            "{message}"
        );
    }

    fn triangle(mode: u32, extra_primitive: &str) -> String {
        let mut b = Builder::default();
        let pos = b.positions(&[0., 0., 0., 1., 0., 0., 0., 1., 0., 1., 1., 0.]);
        b.json(&format!(
            r#""scenes":[{{"nodes":[0]}}],"nodes":[{{"mesh":0,"translation":[0,0,2]}}],
            "meshes":[{{"primitives":[{{"attributes":{{"POSITION":{pos}}},"mode":{mode}}}{extra_primitive}]}}]"#
        ))
    }

    #[test]
    fn reads_strips_and_fans_and_applies_node_transforms() {
        let strip = GltfAsset::open(write_temp("strip.gltf", triangle(5, "").as_bytes())).unwrap();
        let mesh = strip.static_mesh().unwrap();
        assert_eq!(mesh.faces(), &[[0, 1, 2], [2, 1, 3]]);
        assert_eq!(mesh.positions()[3], DVec3::new(1.0, 1.0, 2.0));
        let fan = GltfAsset::open(write_temp("fan.gltf", triangle(6, "").as_bytes())).unwrap();
        assert_eq!(fan.static_mesh().unwrap().faces(), &[[1, 2, 0], [2, 3, 0]]);
        assert!(fan.clips().is_empty());
        assert!(matches!(
            fan.skinned_mesh_at(0, 0.0),
            Err(GeomError::InvalidArgument { .. })
        ));
    }

    #[test]
    fn rejects_unsupported_and_broken_primitives() {
        let (element, message) = gltf_error(GltfAsset::open(write_temp(
            "lines.gltf",
            triangle(1, "").as_bytes(),
        )));
        assert_eq!(element, "mesh 0 primitive 0");
        assert!(message.contains("Lines"), "{message}");

        let (_, message) = gltf_error(GltfAsset::open(write_temp(
            "tris.gltf",
            triangle(4, "").as_bytes(),
        )));
        assert!(
            message.contains("4 indices do not form whole triangles"),
            "{message}"
        );

        let missing = triangle(4, r#",{"attributes":{}}"#);
        let (element, _) = gltf_error(GltfAsset::open(write_temp(
            "missing.gltf",
            missing.as_bytes(),
        )));
        assert!(element.contains("POSITION"), "{element}");

        let dangling = triangle(4, r#",{"attributes":{"POSITION":42}}"#);
        let (element, message) = gltf_error(GltfAsset::open(write_temp(
            "dangling.gltf",
            dangling.as_bytes(),
        )));
        assert_eq!(element, "mesh 0 primitive 1 attribute POSITION");
        assert!(message.contains("accessor 42"), "{message}");

        let long = triangle(4, "").replace(r#""count":4"#, r#""count":5"#);
        let (element, message) =
            gltf_error(GltfAsset::open(write_temp("long.gltf", long.as_bytes())));
        assert_eq!(
            element,
            "mesh 0 primitive 0 attribute POSITION (accessor 0)"
        );
        assert!(
            message.contains("run past the end of bufferView 0"),
            "{message}"
        );
    }

    #[test]
    fn handles_required_extensions() {
        let with = |names: &str| {
            triangle(5, "").replacen('{', &format!(r#"{{"extensionsRequired":[{names}],"#), 1)
        };
        let unlit = with(r#""KHR_materials_unlit","KHR_mesh_quantization""#);
        GltfAsset::open(write_temp("unlit.gltf", unlit.as_bytes())).unwrap();
        let draco = with(r#""KHR_materials_unlit","KHR_draco_mesh_compression""#);
        let (element, message) =
            gltf_error(GltfAsset::open(write_temp("draco.gltf", draco.as_bytes())));
        assert_eq!(element, "extensionsRequired");
        assert!(message.contains("KHR_draco_mesh_compression"), "{message}");
    }

    #[test]
    fn rejects_bad_hierarchies() {
        let cycle = triangle(4, "").replace(
            r#""nodes":[{"mesh":0,"translation":[0,0,2]}]"#,
            r#""nodes":[{"mesh":0,"children":[1]},{"children":[0]}]"#,
        );
        let (element, message) =
            gltf_error(GltfAsset::open(write_temp("cycle.gltf", cycle.as_bytes())));
        assert_eq!(element, "node 0");
        assert!(message.contains("cycle"), "{message}");

        let shared = triangle(4, "").replace(
            r#""nodes":[{"mesh":0,"translation":[0,0,2]}]"#,
            r#""nodes":[{"children":[2]},{"children":[2]},{"mesh":0}]"#,
        );
        let (element, message) = gltf_error(GltfAsset::open(write_temp(
            "shared.gltf",
            shared.as_bytes(),
        )));
        assert_eq!(element, "node 2");
        assert!(message.contains("at most one parent"), "{message}");
    }

    #[test]
    fn loads_external_buffers_and_reports_missing_ones() {
        let json = triangle(5, "");
        let start = json.find("data:").unwrap();
        let end = start + json[start..].find('"').unwrap();
        let payload = &json[start..end];
        let bin = base64::engine::general_purpose::STANDARD
            .decode(payload.split_once(',').unwrap().1)
            .unwrap();
        let path = write_temp(
            "ext.gltf",
            json.replace(payload, "my%20mesh.bin").as_bytes(),
        );
        let (element, message) = gltf_error(GltfAsset::open(&path));
        assert_eq!(element, "buffer 0");
        assert!(message.contains("my mesh.bin"), "{message}");
        std::fs::write(path.with_file_name("my mesh.bin"), &bin).unwrap();
        assert_eq!(
            GltfAsset::open(&path)
                .unwrap()
                .static_mesh()
                .unwrap()
                .vertex_count(),
            4
        );
        std::fs::write(path.with_file_name("my mesh.bin"), &bin[..20]).unwrap();
        let (_, message) = gltf_error(GltfAsset::open(&path));
        assert!(
            message.contains("declares 48 bytes but only 20 were loaded"),
            "{message}"
        );

        let plain = json.replace(";base64,", ",");
        let (_, message) = gltf_error(GltfAsset::open(write_temp("plain.gltf", plain.as_bytes())));
        assert!(message.contains("only base64 data URIs"), "{message}");
        let web = json.replace(payload, "https://example.com/a.bin");
        let (_, message) = gltf_error(GltfAsset::open(write_temp("web.gltf", web.as_bytes())));
        assert!(message.contains("not a relative file path"), "{message}");
    }

    #[test]
    fn weld_exact_keeps_first_occurrences_in_order() {
        let p = [
            DVec3::X,
            DVec3::new(-0.0, 0.0, 0.0),
            DVec3::X,
            DVec3::ZERO,
            DVec3::Y,
        ];
        let (map, representatives) = weld_exact(&p);
        assert_eq!(map, [0, 1, 0, 1, 2]);
        assert_eq!(representatives, [0, 1, 4]);
    }
}
