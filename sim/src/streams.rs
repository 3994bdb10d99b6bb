//! A trial's random streams: one for each thing drawn at random, keyed by the trial's seed and
//! what the stream is for, so that drawing one differently (a wider placement, a camera added)
//! moves nothing else.
//!
//! The specimen's streams (its shape, placement, thickness and look) are also keyed by the
//! fingerprint of the scenario's resolved specimen section: two scenarios that draw their
//! specimens from the same distributions (a method and another on the same eggs) draw the same
//! specimens, trial for trial, so that they are compared paired; two that draw them from
//! different distributions (paper eggs and hard eggs) draw unrelated specimens, instead of the
//! same eggs placed further off. The rig's streams (camera and sensor noise) are keyed by the
//! trial alone.

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use trepan_core::fingerprint::fnv1a64;

use crate::settings::{SimScenario, SpecimenKind};

/// What a stream is drawn for.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[non_exhaustive]
pub enum Purpose {
    /// The specimen's size and form (an egg's length, breadth, asymmetry; a skull's dome).
    Shape,
    /// Where the specimen sits under the circle (offsets, tilts).
    Placement,
    /// The hard and soft layers' thicknesses and the thickness field's seed.
    Thickness,
    /// The specimen's look in the camera.
    Look,
    /// The camera's pixel noise.
    CameraNoise,
    /// The force sensor's noise and bias.
    SensorNoise,
}

impl Purpose {
    /// ChaCha's stream number: distinct streams of one key never overlap.
    fn stream(self) -> u64 {
        match self {
            Purpose::Shape => 1,
            Purpose::Placement => 2,
            Purpose::Thickness => 3,
            Purpose::Look => 4,
            Purpose::CameraNoise => 5,
            Purpose::SensorNoise => 6,
        }
    }

    /// Whether the stream belongs to the specimen (and so to its section's distributions).
    fn of_specimen(self) -> bool {
        matches!(
            self,
            Purpose::Shape | Purpose::Placement | Purpose::Thickness | Purpose::Look
        )
    }
}

/// The streams of one trial.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Streams {
    trial_seed: u64,
    specimen_key: u64,
}

impl Streams {
    /// The streams of the trial whose seed is `trial_seed`, for specimens drawn as the
    /// resolved `scenario` draws them.
    pub fn of(scenario: &SimScenario, trial_seed: u64) -> Self {
        Self::with_specimen_key(trial_seed, specimen_fingerprint(scenario))
    }

    /// The streams of a trial whose specimen section's fingerprint is `specimen_key`.
    pub fn with_specimen_key(trial_seed: u64, specimen_key: u64) -> Self {
        Self {
            trial_seed,
            specimen_key,
        }
    }

    /// The trial's seed.
    pub fn trial_seed(&self) -> u64 {
        self.trial_seed
    }

    /// A fresh generator for `purpose`: the same each time it is asked for.
    pub fn rng(&self, purpose: Purpose) -> ChaCha8Rng {
        let key = if purpose.of_specimen() {
            mix(self.trial_seed ^ mix(self.specimen_key))
        } else {
            self.trial_seed
        };
        let mut rng = ChaCha8Rng::seed_from_u64(key);
        rng.set_stream(purpose.stream());
        rng
    }
}

/// The fingerprint of what a scenario draws its specimens from: the kind and its section
/// (`[egg]` or the resolved `[skull]`) as JSON. Any change to that section, a field added
/// included, draws new specimens: a results-changing change, to be said in its commit.
pub fn specimen_fingerprint(scenario: &SimScenario) -> u64 {
    let section = match scenario.specimen.kind {
        SpecimenKind::Egg => serde_json::to_vec(&("egg", &scenario.egg)),
        SpecimenKind::MouseSkull => serde_json::to_vec(&("mouse_skull", scenario.skull_config())),
    }
    .expect("a section of plain numbers serialises");
    fnv1a64(&section)
}

/// SplitMix64's finaliser: nearby inputs give unrelated outputs.
fn mix(mut z: u64) -> u64 {
    z = z.wrapping_add(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::RngExt;
    use trepan_core::scenario::Dist;

    fn first(streams: &Streams, purpose: Purpose) -> u64 {
        streams.rng(purpose).random()
    }

    const ALL: [Purpose; 6] = [
        Purpose::Shape,
        Purpose::Placement,
        Purpose::Thickness,
        Purpose::Look,
        Purpose::CameraNoise,
        Purpose::SensorNoise,
    ];

    #[test]
    fn each_purpose_has_its_own_reproducible_stream() {
        let s = Streams::of(&SimScenario::paper(), 7);
        let firsts: Vec<u64> = ALL.iter().map(|&p| first(&s, p)).collect();
        for (i, a) in firsts.iter().enumerate() {
            assert_eq!(*a, first(&s, ALL[i]), "{:?} is not reproducible", ALL[i]);
            for b in &firsts[i + 1..] {
                assert_ne!(a, b);
            }
        }
        assert_ne!(
            first(&s, Purpose::Shape),
            first(&Streams::of(&SimScenario::paper(), 8), Purpose::Shape)
        );
    }

    #[test]
    fn another_specimen_section_draws_other_specimens_on_the_same_rig() {
        let paper = SimScenario::paper();
        let mut wider = paper.clone();
        wider.egg.tilt_x_deg = Dist::Normal {
            mean: 0.0,
            std: 6.0,
            min: Some(-18.0),
            max: Some(18.0),
        };
        let (a, b) = (Streams::of(&paper, 3), Streams::of(&wider, 3));
        for p in ALL {
            let same = first(&a, p) == first(&b, p);
            assert_eq!(same, !p.of_specimen(), "{p:?}");
        }
        // A change outside the specimen section (the method, the camera) draws the same ones.
        let mut other_rig = paper.clone();
        other_rig.sim.spindle_rpm *= 2.0;
        assert_eq!(Streams::of(&other_rig, 3), a);
    }
}
