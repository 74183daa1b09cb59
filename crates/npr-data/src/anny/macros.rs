//! MakeHuman's macro parameters and their blending into macro morph targets.
//!
//! The rule of `mpfb2/targets/macrodetails/macro.json` (MakeHuman's macro modifiers): every
//! parameter in `[0, 1]` is split piecewise linearly between named levels,
//!
//! | parameter | levels (value where the level's weight is 1) |
//! | --- | --- |
//! | gender | female 0, male 1 |
//! | age | baby 0, child 0.1875, young 0.5, old 1 |
//! | muscle, weight | min 0, average 0.5, max 1 |
//! | height | minheight 0, (no target) 0.5, maxheight 1 |
//! | proportions | uncommonproportions 0, (no target) 0.5, idealproportions 1 |
//! | race | african, asian, caucasian: the three values normalized to sum 1 |
//!
//! and a combination target gets the product of its parts' level weights (the `combinations`
//! of `macro.json`):
//!
//! - `universal-<gender>-<age>-<muscle>-<weight>`
//! - `height/<gender>-<age>-<muscle>-<weight>-<min|max>height`
//! - `proportions/<gender>-<age>-<muscle>-<weight>-<ideal|uncommon>proportions` (MakeHuman
//!   ships none for babies; their share is dropped, as MakeHuman does)
//! - `<race>-<gender>-<age>`
//!
//! Cup size and breast firmness (`genderagemuscleweightcupsizefirmness`) stay at their average,
//! which has no target. The MakeHuman default (0.5 everywhere, each race 1/3) is not the raw
//! `base.obj`: the three race targets at 1/3 each do not cancel (`docs/data.md` gives the
//! offset), while the `universal-*-young-averagemuscle-averageweight` targets are empty.

use crate::{DataError, Result};

/// The MakeHuman macro parameters, each in `[0, 1]`; [`Default`] is MakeHuman's default human.
/// Serialized as an object with these field names (the benchmark manifests record them).
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct MacroParams {
    /// 0 = female, 1 = male.
    pub gender: f64,
    /// 0 = baby (1 year), 0.1875 = child (11), 0.5 = young adult (25), 1 = old (90).
    pub age: f64,
    /// 0 = minimum, 0.5 = average, 1 = maximum muscularity.
    pub muscle: f64,
    /// 0 = minimum, 0.5 = average, 1 = maximum weight.
    pub weight: f64,
    /// 0 = shortest, 0.5 = average, 1 = tallest.
    pub height: f64,
    /// 0 = uncommon, 0.5 = average, 1 = ideal body proportions.
    pub proportions: f64,
    /// African, Asian, Caucasian shares (normalized to sum 1; all zero means 1/3 each).
    pub race: [f64; 3],
}

impl Default for MacroParams {
    fn default() -> Self {
        Self {
            gender: 0.5,
            age: 0.5,
            muscle: 0.5,
            weight: 0.5,
            height: 0.5,
            proportions: 0.5,
            race: [1.0 / 3.0; 3],
        }
    }
}

/// Race names in the order of [`MacroParams::race`].
pub const RACES: [&str; 3] = ["african", "asian", "caucasian"];

/// `(level, weight)` of a piecewise-linear parameter with `knots` and `names` (one per knot);
/// levels with weight 0 are left out.
fn levels(x: f64, knots: &[f64], names: &[&'static str]) -> Vec<(&'static str, f64)> {
    let x = x.clamp(0.0, 1.0);
    for k in 0..knots.len() - 1 {
        if x <= knots[k + 1] || k + 2 == knots.len() {
            let t = (x - knots[k]) / (knots[k + 1] - knots[k]);
            return [(names[k], 1.0 - t), (names[k + 1], t)]
                .into_iter()
                .filter(|&(_, w)| w > 0.0)
                .collect();
        }
    }
    unreachable!("knots has at least two entries")
}

/// The one-sided parameters (height, proportions): `(level, weight)` of the low level below 0.5,
/// of the high level above it, nothing at 0.5 (the average has no target).
fn one_sided(x: f64, low: &'static str, high: &'static str) -> Option<(&'static str, f64)> {
    let x = x.clamp(0.0, 1.0);
    match x {
        x if x < 0.5 => Some((low, 1.0 - 2.0 * x)),
        x if x > 0.5 => Some((high, 2.0 * x - 1.0)),
        _ => None,
    }
}

impl MacroParams {
    /// Checks that every value is finite and in `[0, 1]` and the race shares are not negative.
    pub fn validate(&self) -> Result<()> {
        let named = [
            ("gender", self.gender),
            ("age", self.age),
            ("muscle", self.muscle),
            ("weight", self.weight),
            ("height", self.height),
            ("proportions", self.proportions),
            ("race[0]", self.race[0]),
            ("race[1]", self.race[1]),
            ("race[2]", self.race[2]),
        ];
        for (name, x) in named {
            if !(0.0..=1.0).contains(&x) {
                return Err(DataError::InvalidArgument {
                    name: "params",
                    message: format!("macro parameter {name} = {x} is outside [0, 1]"),
                });
            }
        }
        Ok(())
    }

    /// The race shares normalized to sum 1 (1/3 each when all are zero).
    pub fn race_shares(&self) -> [f64; 3] {
        let r = self.race.map(|x| x.max(0.0));
        let sum: f64 = r.iter().sum();
        if sum > 0.0 {
            r.map(|x| x / sum)
        } else {
            [1.0 / 3.0; 3]
        }
    }

    /// The `(path relative to targets/macrodetails without .target.gz, weight)` of every macro
    /// target with non-zero weight. Weights outside `[0, 1]` are clamped first.
    pub fn target_weights(&self) -> Vec<(String, f64)> {
        let g = levels(self.gender, &[0.0, 1.0], &["female", "male"]);
        let a = levels(
            self.age,
            &[0.0, 0.1875, 0.5, 1.0],
            &["baby", "child", "young", "old"],
        );
        let m = levels(
            self.muscle,
            &[0.0, 0.5, 1.0],
            &["minmuscle", "averagemuscle", "maxmuscle"],
        );
        let w = levels(
            self.weight,
            &[0.0, 0.5, 1.0],
            &["minweight", "averageweight", "maxweight"],
        );
        let h = one_sided(self.height, "minheight", "maxheight");
        let p = one_sided(self.proportions, "uncommonproportions", "idealproportions");
        let mut out = Vec::new();
        for &(gn, gw) in &g {
            for &(an, aw) in &a {
                for (race, rw) in RACES.iter().zip(self.race_shares()) {
                    if rw > 0.0 {
                        out.push((format!("{race}-{gn}-{an}"), rw * gw * aw));
                    }
                }
                for &(mn, mw) in &m {
                    for &(wn, ww) in &w {
                        let stem = format!("{gn}-{an}-{mn}-{wn}");
                        let base = gw * aw * mw * ww;
                        out.push((format!("universal-{stem}"), base));
                        if let Some((hn, hw)) = h {
                            out.push((format!("height/{stem}-{hn}"), base * hw));
                        }
                        if let (Some((pn, pw)), false) = (p, an == "baby") {
                            out.push((format!("proportions/{stem}-{pn}"), base * pw));
                        }
                    }
                }
            }
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn weight_of(p: &MacroParams, stem: &str) -> f64 {
        p.target_weights()
            .into_iter()
            .filter(|(s, _)| s == stem)
            .map(|(_, w)| w)
            .sum()
    }

    #[test]
    fn default_blends_the_average_adult() {
        let p = MacroParams::default();
        let t = p.target_weights();
        // 2 genders × (3 races + 1 universal).
        assert_eq!(t.len(), 8, "{t:?}");
        assert!(
            (weight_of(&p, "universal-male-young-averagemuscle-averageweight") - 0.5).abs() < 1e-15
        );
        assert!((weight_of(&p, "asian-female-young") - 1.0 / 6.0).abs() < 1e-15);
        assert!(
            t.iter()
                .all(|(s, _)| !s.starts_with("height") && !s.starts_with("prop"))
        );
    }

    #[test]
    fn piecewise_linear_levels_and_products() {
        let p = MacroParams {
            gender: 1.0,
            age: 0.75,
            muscle: 0.25,
            weight: 1.0,
            height: 0.2,
            proportions: 0.9,
            race: [1.0, 0.0, 0.0],
        };
        p.validate().unwrap();
        // age 0.75: young 0.5, old 0.5; muscle 0.25: min 0.5, average 0.5; height 0.2 → min 0.6.
        let u = weight_of(&p, "universal-male-old-minmuscle-maxweight");
        assert!((u - 0.25).abs() < 1e-15, "{u}");
        let h = weight_of(&p, "height/male-young-averagemuscle-maxweight-minheight");
        assert!((h - 0.25 * 0.6).abs() < 1e-15, "{h}");
        let q = weight_of(
            &p,
            "proportions/male-old-averagemuscle-maxweight-idealproportions",
        );
        assert!((q - 0.25 * 0.8).abs() < 1e-12, "{q}");
        assert!((weight_of(&p, "african-male-old") - 0.5).abs() < 1e-15);
        assert_eq!(weight_of(&p, "asian-male-old"), 0.0);
        // Per combination the weights sum to one.
        let universal: f64 = p
            .target_weights()
            .iter()
            .filter(|(s, _)| s.starts_with("universal"))
            .map(|(_, w)| w)
            .sum();
        assert!((universal - 1.0).abs() < 1e-12);
        // Babies have no proportions targets.
        let baby = MacroParams {
            age: 0.0,
            proportions: 1.0,
            ..MacroParams::default()
        };
        assert!(
            baby.target_weights()
                .iter()
                .all(|(s, _)| !s.starts_with("prop"))
        );
        assert!(MacroParams { height: 1.5, ..p }.validate().is_err());
    }
}
