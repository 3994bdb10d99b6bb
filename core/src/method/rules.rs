//! The rules a drilling method is composed of, each with its own settings, and the shipped
//! presets: the paper's, the journal's and trepan's compositions.
//!
//! A rule that a composition does not have is `None`; no setting stands for "off" by a special
//! value. A new method is a new [`MethodRules`] value (docs/design.md, "Adding a method").

use crate::surface::SurfaceModel;

/// Why a rule's setting was refused.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum RuleError {
    /// A fraction that must lie in (0, 1] does not.
    #[error("{name} must lie in (0, 1], got {value}")]
    NotAFraction {
        /// Which setting.
        name: &'static str,
        /// Its value.
        value: f64,
    },
}

fn fraction(name: &'static str, value: f64) -> Result<f64, RuleError> {
    if value > 0.0 && value <= 1.0 {
        Ok(value)
    } else {
        Err(RuleError::NotAFraction { name, value })
    }
}

/// The stop rule: drilling ends when at least `point_fraction` of the points have a completion
/// of at least `completion` (both inclusive; paper: 80 % of the points at ≥ 85 %).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StopRule {
    point_fraction: f64,
    completion: f64,
}

impl StopRule {
    /// Both thresholds must lie in (0, 1].
    pub fn new(point_fraction: f64, completion: f64) -> Result<Self, RuleError> {
        Ok(Self {
            point_fraction: fraction("stop point fraction", point_fraction)?,
            completion: fraction("stop completion", completion)?,
        })
    }

    /// The fraction of points that must be complete.
    pub fn point_fraction(&self) -> f64 {
        self.point_fraction
    }

    /// The completion a point needs to count as complete.
    pub fn completion(&self) -> f64 {
        self.completion
    }

    /// Whether the rule holds for these levels.
    pub fn is_met(&self, levels: &[f64]) -> bool {
        if levels.is_empty() {
            return false;
        }
        let done = levels.iter().filter(|&&c| c >= self.completion).count();
        // A fraction written in decimal (0.8) is not exact in binary; this slack makes exactly
        // 24 of 30 points count as 80 % while 23 of 30 (76.7 %) stays far below it.
        const SLACK: f64 = 1e-12;
        done as f64 / levels.len() as f64 >= self.point_fraction - SLACK
    }
}

/// The surface approach: the force sensor's first contacts fit a surface online, and a point
/// never touched starts `clearance_m` above it plus three of the fit's standard errors there,
/// instead of descending through the air.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SurfaceApproach {
    /// The fitted surface.
    pub model: SurfaceModel,
    /// How far above the fitted surface a never-touched point starts, m.
    pub clearance_m: f64,
}

/// A force-limited feed: a point whose latest pass read a thrust above the limit is not
/// lowered until a pass reads less, and the path goes no deeper where the burr presses too
/// hard. The arm is position-controlled: the command runs ahead of the cut by force ÷
/// stiffness, and capping the force caps that lead whatever the stiffness.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FeedLimit {
    /// The thrust limit, N.
    pub thrust_limit_n: f64,
    /// A lower limit near the end of the cut, if any.
    pub finish: Option<FinishingLimit>,
}

/// The finishing limit: from a completion on, a point is lowered only after a pass that read
/// at most this thrust, because the command's lead springs into the membrane when the last
/// shell under the burr gives way (see docs/experiments/2026-12-24-finishing-the-cut.md).
/// With the hold's [`once_force_settles`](Hold::once_force_settles), a point stalled by it on
/// the membrane's steady force is held as through.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FinishingLimit {
    /// From this completion on.
    pub from_completion: f64,
    /// The limit, N.
    pub thrust_limit_n: f64,
}

/// The hold: a point stops lowering at a completion (or at a believed breakthrough) and is
/// lifted off its floor while the others finish.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Hold {
    /// The completion a point is held at.
    pub completion: f64,
    /// How far a held point is lifted, m ...
    pub lift_m: f64,
    /// ... plus this compliance of the arm and handpiece at the burr times the highest contact
    /// force of the point's latest pass, m/N: while it cuts the burr rides that far above its
    /// command, and springs down by as much once the last shell under it goes.
    pub compliance_m_per_n: Option<f64>,
    /// A point at the hold completion, or at its depth floor whatever its reading, is kept
    /// still until the force over it settles, and only then held: a falling force is shell
    /// still giving way, a steady one the membrane
    /// (see docs/experiments/2026-12-21-hold-on-settled-force.md).
    pub once_force_settles: bool,
}

/// The depth floor: no point is commanded below its sampled surface less the thickness
/// estimate. With the hold's [`once_force_settles`](Hold::once_force_settles) a point that
/// reaches its floor is kept there until its force settles, and released when the floor drops
/// away from it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DepthFloor {
    /// A point kept at its floor is released once the floor has dropped this far below its
    /// command, m: about one surface sample's noise, so that the floor's small changes do not
    /// release and keep a point over and over. Chosen, not fitted
    /// (see docs/experiments/2026-12-21-settled-hold-test-seed.md).
    pub release_m: f64,
}

/// The reading filter: what the planner makes of the network's completions.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ReadingFilter {
    /// The network's readings calibrated against the truth, with their spread (the model
    /// directory's calibration), rather than as the network gives them: holds and floors
    /// compare a reading with completions the truth defines.
    pub calibrated: bool,
    /// Each reading weighed against the force model's (`[perception] force_model`) by their
    /// stated uncertainties.
    pub weigh_force_model: bool,
    /// A point's completion rises to the median of its last this many readings (at least two):
    /// one frame that over-reads a point would otherwise hold it for good.
    pub median_of: Option<usize>,
}

impl ReadingFilter {
    /// Each reading as the network gives it.
    pub const RAW: ReadingFilter = ReadingFilter {
        calibrated: false,
        weigh_force_model: false,
        median_of: None,
    };
}

/// A drilling method: a named composition of rules. Drilling ends when the stop rule holds,
/// or, with a hold, when every point is held, whichever comes first.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MethodRules {
    /// Its name in a scenario (`[method] preset`) and in reports.
    pub name: &'static str,
    /// The stop rule.
    pub stop: Option<StopRule>,
    /// Where a never-touched point starts.
    pub surface: Option<SurfaceApproach>,
    /// The force-limited feed.
    pub feed_limit: Option<FeedLimit>,
    /// The hold.
    pub hold: Option<Hold>,
    /// The depth floor.
    pub depth_floor: Option<DepthFloor>,
    /// What is made of the readings.
    pub reading: ReadingFilter,
}

/// A micrometre and a millinewton in SI: the presets' figures are written in a scenario's units
/// and converted as a scenario's are, so that a preset and a file that sets the same figure
/// drive identical trials.
const UM: f64 = 1e-6;
const MN: f64 = 1e-3;

/// The names of the shipped presets, as a scenario writes them.
pub const PRESETS: [&str; 3] = ["paper", "journal", "trepan"];

impl MethodRules {
    /// The paper's method (arXiv 2303.12265): every point starts at one height and sinks at
    /// (1 − c_i)·v0 until the stop rule holds; the image alone.
    pub fn paper() -> Self {
        Self {
            name: "paper",
            stop: Some(StopRule {
                point_fraction: 0.8,
                completion: 0.85,
            }),
            surface: None,
            feed_limit: None,
            hold: None,
            depth_floor: None,
            reading: ReadingFilter::RAW,
        }
    }

    /// The journal version's (arXiv 2406.14135, as far as its abstract describes it): the
    /// paper's, with a never-touched point starting from a plane fitted to the first contacts.
    /// The journal's force LSTM is not reproduced: force enters through the surface.
    pub fn journal() -> Self {
        Self {
            name: "journal",
            surface: Some(SurfaceApproach {
                model: SurfaceModel::Plane,
                clearance_m: 30.0 * UM,
            }),
            ..Self::paper()
        }
    }

    /// trepan's: a quadric surface approach, a force-limited feed, each point held at a
    /// completion and lifted while the others finish, a depth floor, and calibrated readings
    /// weighed against the force model where one is given; drilling ends when every point is
    /// held.
    pub fn trepan() -> Self {
        Self {
            name: "trepan",
            stop: None,
            surface: Some(SurfaceApproach {
                model: SurfaceModel::Quadric,
                clearance_m: 30.0 * UM,
            }),
            feed_limit: Some(FeedLimit {
                thrust_limit_n: 150.0 * MN,
                finish: None,
            }),
            hold: Some(Hold {
                completion: 0.9,
                lift_m: 20.0 * UM,
                compliance_m_per_n: None,
                once_force_settles: false,
            }),
            depth_floor: Some(DepthFloor {
                release_m: 10.0 * UM,
            }),
            reading: ReadingFilter {
                calibrated: true,
                weigh_force_model: true,
                median_of: None,
            },
        }
    }

    /// The shipped preset of that name ([`PRESETS`]).
    pub fn preset(name: &str) -> Option<Self> {
        match name {
            "paper" => Some(Self::paper()),
            "journal" => Some(Self::journal()),
            "trepan" => Some(Self::trepan()),
            _ => None,
        }
    }

    /// Whether it reads the force sensor: the session errors when the platform sends no
    /// samples.
    pub fn needs_force(&self) -> bool {
        self.surface.is_some()
            || self.feed_limit.is_some()
            || self.depth_floor.is_some()
            || self.hold.is_some_and(|h| h.once_force_settles)
            || self.reading.weigh_force_model
    }

    /// Whether the planner keeps a state per point for it (anything beyond the paper's
    /// descent and stop rule).
    pub fn keeps_point_state(&self) -> bool {
        self.needs_force() || self.hold.is_some() || self.reading.median_of.is_some()
    }

    /// Whether drilling can end: it has a stop rule or a hold.
    pub fn can_end(&self) -> bool {
        self.stop.is_some() || self.hold.is_some()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_preset_is_found_by_its_name_and_can_end() {
        for name in PRESETS {
            let rules = MethodRules::preset(name).unwrap();
            assert_eq!(rules.name, name);
            assert!(rules.can_end(), "{name}");
        }
        assert_eq!(MethodRules::preset("stereo"), None);
    }

    #[test]
    fn only_the_paper_reads_no_force() {
        assert!(!MethodRules::paper().needs_force());
        assert!(!MethodRules::paper().keeps_point_state());
        assert!(MethodRules::journal().needs_force() && MethodRules::trepan().needs_force());
        // A hold at a completion alone keeps state but reads no force.
        let held = MethodRules {
            hold: MethodRules::trepan().hold,
            ..MethodRules::paper()
        };
        assert!(!held.needs_force() && held.keeps_point_state());
    }

    #[test]
    fn stop_rule_is_inclusive_at_eighty_percent() {
        let rule = StopRule::new(0.8, 0.85).unwrap();
        let levels = |done: usize| -> Vec<f64> {
            (0..30)
                .map(|i| if i < done { 0.85 } else { 0.849_999 })
                .collect()
        };
        assert!(rule.is_met(&levels(24)), "24/30 = 80 % exactly must stop");
        assert!(rule.is_met(&levels(30)));
        assert!(!rule.is_met(&levels(23)), "23/30 must not stop");
        // Other n where the fraction is exact in decimal but not in binary.
        let rule = StopRule::new(0.7, 0.9).unwrap();
        let ten = |done: usize| -> Vec<f64> { (0..10).map(|i| (i < done) as u8 as f64).collect() };
        assert!(rule.is_met(&ten(7)));
        assert!(!rule.is_met(&ten(6)));
        assert!(!rule.is_met(&[]));
    }

    #[test]
    fn the_stop_rule_refuses_bad_fractions_naming_the_value() {
        assert!(StopRule::new(0.8, 0.85).is_ok() && StopRule::new(1.0, 1.0).is_ok());
        for (f, c, bad) in [
            (0.0, 0.85, 0.0),
            (1.5, 0.85, 1.5),
            (0.8, f64::NAN, f64::NAN),
            (0.8, -0.1, -0.1),
        ] {
            match StopRule::new(f, c) {
                Err(RuleError::NotAFraction { value, .. }) => {
                    assert!(value == bad || (value.is_nan() && bad.is_nan()), "{value}")
                }
                other => panic!("({f}, {c}): {other:?}"),
            }
        }
    }
}
