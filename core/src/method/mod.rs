//! The drilling methods the planner can follow (docs/design.md, "Methods").
//!
//! A method is a composition of rules ([`rules`]): the stop rule, the surface approach, the
//! force-limited feed, the hold, the depth floor and the reading filter. The shipped presets
//! are [`MethodRules::paper`], [`MethodRules::journal`] and [`MethodRules::trepan`]; a scenario
//! picks one with `[method] preset` and may override a rule in its own table. The per-point
//! state the rules keep is [`MethodState`] ([`state`]).

pub mod rules;
pub mod state;

pub use rules::{
    DepthFloor, FeedLimit, FinishingLimit, Hold, MethodRules, PRESETS, ReadingFilter, RuleError,
    StopRule, SurfaceApproach,
};
pub use state::{MethodState, Phase};

/// The least completion at which a breakthrough the force shows is believed. The force alone is
/// not enough: on the paper's eggs the detector also fires where the shell is not through, and
/// a point held there fails the egg (see docs/experiments/2026-12-18-breakthrough-detector.md).
pub const BREAKTHROUGH_PLAUSIBLE_FROM: f64 = 0.5;

/// The completion at which reports count a point as completed, whatever the method: the
/// paper's stop completion (§V-A), one yardstick so that methods compare.
pub const REPORTED_COMPLETION: f64 = 0.85;
