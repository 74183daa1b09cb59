//! The animal set of the image metrics (FID, KID, classifier accuracy): every identity of the
//! shared data that has ground-truth variations, with its template, its variations, its up and
//! front axes and where they come from.
//!
//! The paper's DeformingThings4D animals are not redistributable; this is the largest honest set
//! that the shared data holds (`../shared/data/README.md`):
//!
//! | identity | variations | from |
//! | --- | --- | --- |
//! | horse | 58 | Sumner & Popović: 10 poses + 48 gallop frames |
//! | elephant | 58 | Sumner & Popović: 10 poses + 48 gallop frames (deformation transfers of the horse's) |
//! | cat | 9 | Sumner & Popović poses |
//! | lion | 9 | Sumner & Popović poses (deformation transfers of the cat's) |
//! | wolf | 27 | exact linear-blend skinning (Songrun Liu 2015) |
//! | cow | 9 | exact linear-blend skinning |
//! | cheburashka | 16 | exact linear-blend skinning |
//! | fox | 3 clips × `frames_per_clip` | Khronos glTF Fox (Survey, Walk, Run), skinned |
//! | cesium-man | 1 clip × `frames_per_clip` | Khronos glTF CesiumMan walk, skinned |
//!
//! Each identity is reduced to its largest connected component (template and variations alike,
//! through one clean map): the Jacobian variant's Poisson solve needs one component, and the
//! wolf has three (the two small ones, its eyes, are dropped). The `source` line says what was
//! removed. The camel has a rest mesh only (no variations), so it is not in the set. Every identity is
//! +Y up with its front towards +Z (glTF's convention; checked on renders of each template from
//! the front, the left and above), so one orientation frames them all and a pose moves between
//! them without a rotation.

use npr_geom::{CleanOptions, clean};

use crate::{DataPaths, PoseSet, Result, characters, lbs::RiggedMesh, sumner};

/// One identity: the template and its ground-truth variations, and their source.
#[derive(Clone, Debug)]
pub struct AnimalIdentity {
    /// Template (rest) and variations, named after the identity.
    pub poses: PoseSet,
    /// Where the variations come from, for reports.
    pub source: String,
}

/// Names of the identities of [`animal_set`], in its order.
pub const ANIMAL_NAMES: [&str; 9] = [
    "horse",
    "elephant",
    "cat",
    "lion",
    "wolf",
    "cow",
    "cheburashka",
    "fox",
    "cesium-man",
];

/// Loads the identities named in `names` (each one of [`ANIMAL_NAMES`]; all of them when
/// `names` is empty), in [`ANIMAL_NAMES`] order; the glTF characters are sampled at
/// `frames_per_clip` evenly spaced times per clip.
///
/// Fails when the shared data is missing (naming the file) or a name is unknown (naming the
/// accepted ones).
pub fn animal_set(
    paths: &DataPaths,
    names: &[String],
    frames_per_clip: usize,
) -> Result<Vec<AnimalIdentity>> {
    if let Some(unknown) = names.iter().find(|n| !ANIMAL_NAMES.contains(&n.as_str())) {
        return Err(crate::DataError::InvalidArgument {
            name: "identity",
            message: format!(
                "{unknown:?} is not an identity of the animal set; use one of {}",
                ANIMAL_NAMES.join(", ")
            ),
        });
    }
    ANIMAL_NAMES
        .iter()
        .filter(|n| names.is_empty() || names.iter().any(|m| m == *n))
        .map(|&name| load(paths, name, frames_per_clip))
        .collect()
}

fn load(paths: &DataPaths, name: &str, frames_per_clip: usize) -> Result<AnimalIdentity> {
    let (poses, source) = match name {
        "horse" | "elephant" => {
            let (poses, gallop) = if name == "horse" {
                (sumner::horse_poses(paths)?, sumner::horse_gallop(paths)?)
            } else {
                (
                    sumner::elephant_poses(paths)?,
                    sumner::elephant_gallop(paths)?,
                )
            };
            let (template, frames) = gallop.into_parts();
            let mut all = poses.into_parts().1;
            all.extend(frames);
            (
                PoseSet::new(name, template, all)?,
                "Sumner & Popović 2004: 10 poses and 48 gallop frames".to_owned(),
            )
        }
        "cat" | "lion" => {
            let set = if name == "cat" {
                sumner::cat(paths)?
            } else {
                sumner::lion(paths)?
            };
            (set, "Sumner & Popović 2004: 9 poses".to_owned())
        }
        "wolf" | "cow" | "cheburashka" => {
            let rigged = RiggedMesh::load(paths, name)?;
            (
                rigged.pose_set()?,
                format!(
                    "{} posed meshes of exact linear-blend skinning (Songrun Liu 2015)",
                    rigged.poses.len()
                ),
            )
        }
        "fox" => (
            characters::fox(paths, frames_per_clip)?,
            format!("Khronos glTF Fox: Survey, Walk and Run, {frames_per_clip} frames each"),
        ),
        _ => (
            characters::cesium_man(paths, frames_per_clip)?,
            format!("Khronos glTF CesiumMan: its walk, {frames_per_clip} frames"),
        ),
    };
    let (template, variations) = poses.into_parts();
    let cleaned = clean(
        &template,
        &CleanOptions {
            keep_largest_component: true,
            ..CleanOptions::default()
        },
    )?;
    let variations = variations
        .iter()
        .map(|pose| cleaned.map.apply(pose))
        .collect::<npr_geom::Result<Vec<_>>>()?;
    let mut template = cleaned.mesh;
    template.set_name(name);
    let source = if cleaned.summary.removed_components > 0 {
        format!(
            "{source}; {} small component(s) of {} faces removed",
            cleaned.summary.removed_components, cleaned.summary.removed_component_faces
        )
    } else {
        source
    };
    Ok(AnimalIdentity {
        poses: PoseSet::new(name, template, variations)?,
        source,
    })
}
