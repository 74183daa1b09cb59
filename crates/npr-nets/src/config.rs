//! Network sizes: [`NetsConfig::default`] is the authors' configuration (with the project's
//! blocks in g; [`NetsConfig::with_authors_blocks`] switches to theirs), [`NetsConfig::small`]
//! one that trains on a 2-core CPU in minutes, [`NetsConfig::small_rest`] the project's CPU
//! default (small with K = 100 sampled at rest), [`NetsConfig::small_authors`] small with the
//! authors' blocks and K = 100.

use serde::{Deserialize, Serialize};

use crate::layers::{NormKind, Pooling};
use crate::{NetsError, Result, Variant};

/// How the extractor's transitions down aggregate each sampled centre's k nearest points.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub enum TransitionKind {
    /// [`crate::layers::TransitionDown`]: PointNet++-style `Linear([p_j − p_c, x_j])` → norm →
    /// ReLU, pooled as [`ExtractorConfig::pooling`] says.
    #[default]
    Pooled,
    /// [`crate::layers::TransitionAttention`]: the authors' two-pass vector cross-attention from
    /// each centre to its neighbours, with a centre residual.
    Attention,
}

/// The blocks over the K keypoints at the end of the extractor.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub enum FinalBlockKind {
    /// [`crate::layers::FullAttention`]: multi-head dot-product attention with an absolute
    /// positional MLP, then a residual MLP.
    #[default]
    DotProduct,
    /// [`crate::layers::VectorAttention`] over all K keypoints (every keypoint attends to every
    /// keypoint, `δ = MLP((p_i − p_j) / s)` with the keypoints' length scale), then a residual
    /// MLP: the authors' Point Transformer blocks with `group_all`.
    Vector,
}

/// Where the extractor samples its levels and finds neighbours, and so where the applier looks up
/// the keypoints of a target query.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub enum SamplingFrame {
    /// The paper's: FPS and neighbours on the posed tokens, and each target query (at rest)
    /// reads its nearest POSED keypoints. Once a limb moves farther than a few keypoint
    /// spacings, a query of that limb reads the keypoints of whatever moved into its rest
    /// place, not its own.
    #[default]
    Posed,
    /// FPS and neighbours on the same tokens of the source template at rest
    /// ([`crate::Tokens::with_rest`]); the attention offsets inside the extractor are still the
    /// posed ones. Each keypoint keeps its rest position as its anchor
    /// ([`crate::PoseLatent::anchors`]) and a target query reads its nearest anchors, so it
    /// always reads the keypoints of its own body part, however far the pose moved them. The
    /// latent's keypoints are still the posed positions.
    Rest,
}

impl std::str::FromStr for SamplingFrame {
    type Err = NetsError;

    /// `posed` or `rest`.
    fn from_str(name: &str) -> Result<Self> {
        match name {
            "posed" => Ok(Self::Posed),
            "rest" => Ok(Self::Rest),
            other => Err(NetsError::InvalidConfig(format!(
                "sampling `{other}`: expected `posed` or `rest`"
            ))),
        }
    }
}

/// The fixed length scales the extractor's neighbour offsets are divided by, one per
/// neighbourhood of [`crate::ExtractorPlan`] (unit-cube lengths, positive).
///
/// Fixed per model, not recomputed per input, so a token's features depend only on its own
/// neighbourhood; [`NetsConfig::with_length_scales_of`] measures them on the source template at
/// rest (the mean non-zero neighbour distance of each neighbourhood), which keeps the
/// positional MLPs' inputs O(1) on the poses they are trained on.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct ExtractorScales {
    /// Input tokens among themselves (`k_input` neighbours).
    pub input: f64,
    /// Mid-level points among themselves (`k_block`).
    pub mid: f64,
    /// Keypoints among themselves (`k_block`).
    pub keypoints: f64,
    /// Mid-level points to their input-token neighbours (`k_down`).
    pub down_mid: f64,
    /// Keypoints to their mid-level neighbours (`k_down`).
    pub down_keypoints: f64,
}

impl ExtractorScales {
    /// Every scale 1: raw unit-cube offsets, as the authors' code uses them.
    pub const RAW: Self = Self {
        input: 1.0,
        mid: 1.0,
        keypoints: 1.0,
        down_mid: 1.0,
        down_keypoints: 1.0,
    };

    fn named(&self) -> [(&'static str, f64); 5] {
        [
            ("input", self.input),
            ("mid", self.mid),
            ("keypoints", self.keypoints),
            ("down_mid", self.down_mid),
            ("down_keypoints", self.down_keypoints),
        ]
    }
}

/// Sizes of the pose extractor g.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct ExtractorConfig {
    /// Subsample the input to this many tokens by FPS before the first block (`None`: all).
    pub max_input_tokens: Option<usize>,
    /// Width of the first two levels (the authors' 120).
    pub token_width: usize,
    /// Width of the last level and of the keypoint features `D` (256).
    pub latent_dim: usize,
    /// Neighbours of the first block, among all input tokens (10).
    pub k_input: usize,
    /// Neighbours pooled by each transition down (16).
    pub k_down: usize,
    /// Neighbours of the blocks after each transition (16).
    pub k_block: usize,
    /// Points after the first transition (500; fewer if the input has fewer).
    pub mid_points: usize,
    /// Keypoints `K` after the second transition (100).
    pub keypoints: usize,
    /// Full self-attention blocks over the keypoints (3).
    pub full_attention_blocks: usize,
    /// Heads of those blocks ([`FinalBlockKind::DotProduct`] only).
    pub heads: usize,
    /// Normalization of every block.
    pub norm: NormKind,
    /// Pooling of the transitions down ([`TransitionKind::Pooled`] only).
    pub pooling: Pooling,
    /// Length scales of the neighbour offsets.
    pub length_scales: ExtractorScales,
    /// The operator of the transitions down (the authors': [`TransitionKind::Attention`]).
    #[serde(default)]
    pub transition: TransitionKind,
    /// The blocks over the keypoints, `full_attention_blocks` of them (the authors':
    /// [`FinalBlockKind::Vector`]; `heads` only matters for [`FinalBlockKind::DotProduct`]).
    #[serde(default)]
    pub final_blocks: FinalBlockKind,
    /// A residual point-wise MLP after the blocks of the mid level (after `lift`) and of the
    /// keypoint level too, not only before them (the authors' `ElementwiseMLP` before and
    /// after).
    #[serde(default)]
    pub mlp_after_blocks: bool,
    /// Where the levels are sampled (the paper's: [`SamplingFrame::Posed`]).
    #[serde(default)]
    pub sampling: SamplingFrame,
}

impl Default for ExtractorConfig {
    fn default() -> Self {
        Self {
            max_input_tokens: None,
            token_width: 120,
            latent_dim: 256,
            k_input: 10,
            k_down: 16,
            k_block: 16,
            mid_points: 500,
            keypoints: 100,
            full_attention_blocks: 3,
            heads: 4,
            norm: NormKind::Layer,
            pooling: Pooling::Attentive,
            length_scales: ExtractorScales::RAW,
            transition: TransitionKind::Pooled,
            final_blocks: FinalBlockKind::DotProduct,
            mlp_after_blocks: false,
            sampling: SamplingFrame::Posed,
        }
    }
}

/// How the Jacobian variant reads h's nine outputs per face.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub enum JacobianForm {
    /// `J = I + O`: any 3×3 matrix, reflections included (the authors').
    #[default]
    Free,
    /// `J = R(ω) · (I + ½ S)²` ([`crate::layers::polar_jacobians`]): a rotation times a
    /// symmetric positive semi-definite stretch, never a reflection.
    Polar,
}

impl std::str::FromStr for JacobianForm {
    type Err = NetsError;

    /// `free` or `polar`.
    fn from_str(name: &str) -> Result<Self> {
        match name {
            "free" => Ok(Self::Free),
            "polar" => Ok(Self::Polar),
            other => Err(NetsError::InvalidConfig(format!(
                "Jacobian form `{other}`: expected `free` (I + O) or `polar` (R(ω)(I + S/2)²)"
            ))),
        }
    }
}

/// Sizes of the pose applier h.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct ApplierConfig {
    /// Keypoint feature width `D`; must equal the extractor's.
    pub latent_dim: usize,
    /// Cross-attention width (200).
    pub width: usize,
    /// Nearest keypoints per query (7), plus the global token.
    pub k: usize,
    /// Width of the residual head (128).
    pub head_width: usize,
    /// Residual blocks of the head (5).
    pub head_blocks: usize,
    /// The fixed length scale that query-to-keypoint offsets are divided by (unit-cube length;
    /// see [`ExtractorScales`]). Fixed, so h is a local field: a query's output depends only on
    /// its position and the latent, never on the other queries of the target.
    pub length_scale: f64,
    /// How the Jacobian variant reads the head's nine outputs (the vertex variant ignores it).
    #[serde(default)]
    pub jacobian: JacobianForm,
}

impl Default for ApplierConfig {
    fn default() -> Self {
        Self {
            latent_dim: 256,
            width: 200,
            k: 7,
            head_width: 128,
            head_blocks: 5,
            length_scale: 1.0,
            jacobian: JacobianForm::Free,
        }
    }
}

/// The sizes of a pose extractor and its pose applier.
///
/// [`NetsConfig::default`] and [`NetsConfig::small`] carry raw offsets (every length scale 1);
/// training measures the scales on the source template first
/// ([`NetsConfig::with_length_scales_of`]).
///
/// Serialized as `{"variant": …, "extractor": …, "applier": …}`; files written before the
/// variant was one field (with `extractor.tokens` and `applier.output`) still read, and a
/// file whose two fields name different variants is refused.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(try_from = "NetsConfigFile")]
pub struct NetsConfig {
    /// The representation: g's tokens and h's outputs.
    pub variant: Variant,
    /// The pose extractor g.
    pub extractor: ExtractorConfig,
    /// The pose applier h.
    pub applier: ApplierConfig,
}

/// The configurations a user names: `small` ([`NetsConfig::small_rest`], the project's CPU
/// default), `small-posed` ([`NetsConfig::small`]), `small-authors`
/// ([`NetsConfig::small_authors`]), `paper` or `default` (the authors' sizes), or the path of a
/// NetsConfig JSON file (as a model folder's `nets.json` holds it).
impl std::str::FromStr for NetsConfig {
    type Err = NetsError;

    fn from_str(name: &str) -> Result<Self> {
        Ok(match name {
            "small" => Self::small_rest(),
            "small-posed" => Self::small(),
            "small-authors" => Self::small_authors(),
            "paper" | "default" => Self::default(),
            file => {
                let path = std::path::Path::new(file);
                let text = std::fs::read_to_string(path).map_err(|source| NetsError::Io {
                    path: path.to_path_buf(),
                    source: std::io::Error::new(
                        source.kind(),
                        format!(
                            "{source}; a configuration is `small`, `small-posed`, \
                             `small-authors`, `paper` or a NetsConfig JSON file"
                        ),
                    ),
                })?;
                serde_json::from_str(&text).map_err(|source| NetsError::Json {
                    path: path.to_path_buf(),
                    source,
                })?
            }
        })
    }
}

impl NetsConfig {
    /// A configuration that trains on a 2-core CPU in minutes: K = 48 keypoints of D = 64,
    /// widths 32/64, 192 mid-level points, one full-attention block, head 64 × 3, input
    /// subsampled to at most 1500 tokens.
    pub fn small() -> Self {
        Self {
            variant: Variant::Jacobian,
            extractor: ExtractorConfig {
                max_input_tokens: Some(1500),
                token_width: 32,
                latent_dim: 64,
                mid_points: 192,
                keypoints: 48,
                full_attention_blocks: 1,
                ..ExtractorConfig::default()
            },
            applier: ApplierConfig {
                latent_dim: 64,
                width: 64,
                head_width: 64,
                head_blocks: 3,
                ..ApplierConfig::default()
            },
        }
    }

    /// The project's CPU default: [`NetsConfig::small`]'s widths with K = 100 keypoints (from
    /// 400 mid-level points) sampled at rest ([`SamplingFrame::Rest`]) and h's cross-attention
    /// and head at width 96 instead of 64. On the embedded body, same 800 steps and seed, K =
    /// 100 at rest lowers held-out PMD by 30 % and out-of-distribution PMD by 69 % against
    /// `small` (docs/results.md, "Generalization"); at the default's 6000 steps the wider h
    /// lowers held-out PMD by 17–25 % and out-of-distribution PMD by 1–16 % (three seeds) for
    /// 1.2–1.4× the training time on two threads (1.37× on the default's own run: "The
    /// out-of-distribution ratio is a fitting ratio"). A wider latent or g bought nothing there.
    pub fn small_rest() -> Self {
        let mut config = Self::small();
        config.extractor.keypoints = 100;
        config.extractor.mid_points = 400;
        config.extractor.sampling = SamplingFrame::Rest;
        config.applier.width = 96;
        config.applier.head_width = 96;
        config
    }

    /// [`NetsConfig::small`] with the authors' blocks ([`NetsConfig::with_authors_blocks`]) and
    /// the paper's K = 100 keypoints (from 400 mid-level points); the other sizes are small's.
    pub fn small_authors() -> Self {
        let mut config = Self::small().with_authors_blocks();
        config.extractor.keypoints = 100;
        config.extractor.mid_points = 400;
        config
    }

    /// The same sizes with the blocks of the authors' extractor: transitions down by vector
    /// cross-attention ([`TransitionKind::Attention`]), vector attention over all keypoints at
    /// the end ([`FinalBlockKind::Vector`]) and a point-wise MLP after each level's block too
    /// (`mlp_after_blocks`). Applied to [`NetsConfig::default`] it is the authors' extractor
    /// up to the normalization ([`ExtractorConfig::norm`]) and the points listed on each layer.
    pub fn with_authors_blocks(mut self) -> Self {
        self.extractor.transition = TransitionKind::Attention;
        self.extractor.final_blocks = FinalBlockKind::Vector;
        self.extractor.mlp_after_blocks = true;
        self
    }

    /// The same sizes for `variant` (the vertex variant of Sec. 3.2 reads vertex tokens and
    /// writes vertex positions).
    pub fn with_variant(mut self, variant: Variant) -> Self {
        self.variant = variant;
        self
    }

    /// The same sizes with the choices a command line may override (`None`: keep this
    /// configuration's): where g samples its keypoints and how h reads its Jacobians.
    pub fn with_choices(
        mut self,
        sampling: Option<SamplingFrame>,
        jacobian: Option<JacobianForm>,
    ) -> Self {
        if let Some(sampling) = sampling {
            self.extractor.sampling = sampling;
        }
        if let Some(form) = jacobian {
            self.applier.jacobian = form;
        }
        self
    }

    /// Checks that the sizes fit together.
    pub fn validate(&self) -> Result<()> {
        let (e, a) = (&self.extractor, &self.applier);
        let bad = |m: String| Err(NetsError::InvalidConfig(m));
        if e.latent_dim != a.latent_dim {
            return bad(format!(
                "extractor latent_dim {} differs from applier latent_dim {}",
                e.latent_dim, a.latent_dim
            ));
        }
        let sizes = [
            ("token_width", e.token_width),
            ("latent_dim", e.latent_dim),
            ("k_input", e.k_input),
            ("k_down", e.k_down),
            ("k_block", e.k_block),
            ("keypoints", e.keypoints),
            ("heads", e.heads),
            ("applier width", a.width),
            ("applier k", a.k),
            ("head_width", a.head_width),
        ];
        if let Some((name, _)) = sizes.iter().find(|(_, v)| *v == 0) {
            return bad(format!("{name} must be positive"));
        }
        let scales = e
            .length_scales
            .named()
            .into_iter()
            .chain([("applier", a.length_scale)]);
        for (name, s) in scales {
            if !(s.is_finite() && s > 0.0) {
                return bad(format!(
                    "length scale {name} is {s}; it must be a positive length (measure the \
                     scales with NetsConfig::with_length_scales_of)"
                ));
            }
        }
        if e.final_blocks == FinalBlockKind::DotProduct && !e.latent_dim.is_multiple_of(e.heads) {
            return bad(format!(
                "{} heads do not divide latent_dim {} (dot-product final blocks)",
                e.heads, e.latent_dim
            ));
        }
        if e.mid_points < e.keypoints {
            return bad(format!(
                "mid_points {} is below keypoints {}",
                e.mid_points, e.keypoints
            ));
        }
        if e.max_input_tokens.is_some_and(|m| m < e.mid_points) {
            return bad(format!(
                "max_input_tokens {:?} is below mid_points {}",
                e.max_input_tokens, e.mid_points
            ));
        }
        Ok(())
    }
}

/// What a configuration file holds: [`NetsConfig`], or the layout from before the variant was
/// one field, when g's token kind and h's output were two (`extractor.tokens`: `Faces` or
/// `Vertices`, `applier.output`: `Jacobians` or `Vertices`).
#[derive(Deserialize)]
struct NetsConfigFile {
    variant: Option<Variant>,
    extractor: ExtractorFile,
    applier: ApplierFile,
}

#[derive(Deserialize)]
struct ExtractorFile {
    #[serde(flatten)]
    config: ExtractorConfig,
    tokens: Option<LegacyKind>,
}

#[derive(Deserialize)]
struct ApplierFile {
    #[serde(flatten)]
    config: ApplierConfig,
    output: Option<LegacyKind>,
}

/// The old names: `Faces` and `Jacobians` are the Jacobian variant, `Vertices` the vertex one.
#[derive(Clone, Copy, Debug, Deserialize)]
enum LegacyKind {
    #[serde(alias = "Jacobians")]
    Faces,
    Vertices,
}

impl From<LegacyKind> for Variant {
    fn from(kind: LegacyKind) -> Self {
        match kind {
            LegacyKind::Faces => Variant::Jacobian,
            LegacyKind::Vertices => Variant::Vertex,
        }
    }
}

impl TryFrom<NetsConfigFile> for NetsConfig {
    type Error = String;

    fn try_from(file: NetsConfigFile) -> std::result::Result<Self, String> {
        let named = [
            ("variant", file.variant),
            ("extractor.tokens", file.extractor.tokens.map(Variant::from)),
            ("applier.output", file.applier.output.map(Variant::from)),
        ];
        let mut variant = None;
        for (field, v) in named {
            match (variant, v) {
                (_, None) => {}
                (None, Some(v)) => variant = Some((field, v)),
                (Some((first, a)), Some(b)) if a != b => {
                    return Err(format!(
                        "{first} says the {a} variant but {field} the {b} variant; a network \
                         pair is one variant: write `\"variant\": \"jacobian\"` or `\"vertex\"`"
                    ));
                }
                (Some(_), Some(_)) => {}
            }
        }
        Ok(NetsConfig {
            variant: variant.map_or_else(Variant::default, |(_, v)| v),
            extractor: file.extractor.config,
            applier: file.applier.config,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn configurations_and_sampling_frames_parse_from_their_names_and_files() {
        assert_eq!(
            "small".parse::<NetsConfig>().unwrap(),
            NetsConfig::small_rest()
        );
        assert_eq!(
            "small-posed".parse::<NetsConfig>().unwrap(),
            NetsConfig::small()
        );
        assert_eq!(
            "paper".parse::<NetsConfig>().unwrap(),
            NetsConfig::default()
        );
        let dir = tempfile::tempdir().unwrap();
        let file = dir.path().join("nets.json");
        let mut custom = NetsConfig::small();
        custom.extractor.keypoints = 64;
        std::fs::write(&file, serde_json::to_string(&custom).unwrap()).unwrap();
        assert_eq!(
            file.to_str().unwrap().parse::<NetsConfig>().unwrap(),
            custom
        );

        let missing = "tiny".parse::<NetsConfig>().unwrap_err().to_string();
        assert!(
            missing.contains("tiny") && missing.contains("small-posed"),
            "{missing}"
        );
        std::fs::write(&file, "{").unwrap();
        let broken = file.to_str().unwrap().parse::<NetsConfig>().unwrap_err();
        assert!(matches!(broken, NetsError::Json { .. }), "{broken:?}");

        assert_eq!(
            "rest".parse::<SamplingFrame>().unwrap(),
            SamplingFrame::Rest
        );
        assert_eq!(
            "posed".parse::<SamplingFrame>().unwrap(),
            SamplingFrame::Posed
        );
        assert!("upright".parse::<SamplingFrame>().is_err());
    }

    /// The ablation files of docs/results.md (issue 10's table of the authors' blocks) are
    /// `small` with exactly the change their names say, so the table measures what it claims.
    #[test]
    fn the_ablation_files_are_small_with_the_named_blocks() {
        let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../assets/configs");
        let read = |name: &str| {
            let path = dir.join(format!("ablation-{name}.json"));
            path.to_str().unwrap().parse::<NetsConfig>().unwrap()
        };
        // The ablation of the authors' blocks (docs/results.md) was measured with the 64-wide h
        // that `small_rest` had until 2026-12-25; the files keep those sizes so its commands
        // reproduce it.
        let mut small = NetsConfig::small_rest();
        small.applier.width = 64;
        small.applier.head_width = 64;
        let with = |change: fn(&mut ExtractorConfig)| {
            let mut config = small;
            change(&mut config.extractor);
            config
        };
        assert_eq!(read("small"), small);
        assert_eq!(
            read("small-transition-attention"),
            with(|e| e.transition = TransitionKind::Attention)
        );
        assert_eq!(
            read("small-vector-final"),
            with(|e| e.final_blocks = FinalBlockKind::Vector)
        );
        assert_eq!(read("small-mlp-after"), with(|e| e.mlp_after_blocks = true));
        assert_eq!(read("small-authors-blocks"), small.with_authors_blocks());
    }

    #[test]
    fn files_of_the_two_field_layout_read_and_a_mixed_pair_is_refused() {
        let current =
            serde_json::to_value(NetsConfig::small().with_variant(Variant::Vertex)).unwrap();
        assert_eq!(current["variant"], "vertex");
        let legacy = |tokens: &str, output: &str| {
            let mut v = current.clone();
            v.as_object_mut().unwrap().remove("variant");
            v["extractor"]["tokens"] = tokens.into();
            v["applier"]["output"] = output.into();
            serde_json::from_value::<NetsConfig>(v)
        };
        assert_eq!(
            legacy("Vertices", "Vertices").unwrap(),
            NetsConfig::small().with_variant(Variant::Vertex)
        );
        assert_eq!(legacy("Faces", "Jacobians").unwrap(), NetsConfig::small());
        let mixed = legacy("Faces", "Vertices").unwrap_err().to_string();
        assert!(
            mixed.contains("extractor.tokens") && mixed.contains("applier.output"),
            "{mixed}"
        );
        // A current file that still carries an old field agreeing with it reads too.
        let mut both = current.clone();
        both["extractor"]["tokens"] = "Vertices".into();
        assert_eq!(
            serde_json::from_value::<NetsConfig>(both).unwrap().variant,
            Variant::Vertex
        );
    }
}
