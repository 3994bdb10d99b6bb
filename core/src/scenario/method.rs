//! `[method]`: which preset drills ([`MethodRules::preset`]), the rules switched off, and
//! each rule's settings overridden in its own table.
//!
//! ```toml
//! [method]
//! preset = "trepan"
//! without = ["depth_floor"]     # optional
//!
//! [method.hold]                 # only what differs from the preset
//! once_force_settles = true
//! lift_um = 40.0
//! ```
//!
//! A table for a rule the composition does not have is refused with its field named: a
//! setting must never silently do nothing.

use serde::{Deserialize, Serialize};

use crate::method::{DepthFloor, FeedLimit, FinishingLimit, Hold, MethodRules, PRESETS, StopRule};
use crate::scenario::validate::Validator;

/// The longest median window, in readings: at the shipped scenarios' 5 Hz, 20 s, under a lap
/// (25 s); a longer one would have a point's completion trail its last pass by a lap.
pub const MAX_MEDIAN_OF: usize = 100;

/// The rules that `without` may name.
const RULES: [&str; 5] = ["stop", "surface", "feed_limit", "hold", "depth_floor"];

/// `[method]` as written: the preset and what differs from it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MethodConfig {
    /// `"paper"`, `"journal"` or `"trepan"` ([`PRESETS`]).
    pub preset: String,
    /// Rules of the preset switched off (`"stop"`, `"surface"`, `"feed_limit"`, `"hold"`,
    /// `"depth_floor"`).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub without: Vec<String>,
    /// `[method.stop]`: the stop rule.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub stop: Option<StopTable>,
    /// `[method.surface]`: the surface approach.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub surface: Option<SurfaceTable>,
    /// `[method.feed_limit]`: the force-limited feed.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub feed_limit: Option<FeedLimitTable>,
    /// `[method.hold]`: the hold.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub hold: Option<HoldTable>,
    /// `[method.depth_floor]`: the depth floor.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub depth_floor: Option<DepthFloorTable>,
    /// `[method.reading]`: the reading filter.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub reading: Option<ReadingTable>,
}

impl Default for MethodConfig {
    /// The paper's method as its preset has it.
    fn default() -> Self {
        Self::of_preset("paper")
    }
}

/// `[method.stop]` ([`StopRule`]).
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct StopTable {
    /// Stop when at least this fraction of the points ...
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub point_fraction: Option<f64>,
    /// ... has at least this completion.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub completion: Option<f64>,
}

/// `[method.surface]` ([`crate::method::SurfaceApproach`]).
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SurfaceTable {
    /// A never-touched point starts this far above the fitted surface (plus three of the
    /// fit's standard errors there).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub clearance_um: Option<f64>,
}

/// `[method.feed_limit]` ([`FeedLimit`]).
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FeedLimitTable {
    /// A point whose last pass read more thrust than this is not lowered until a pass reads
    /// less.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub thrust_limit_mn: Option<f64>,
    /// `[method.feed_limit.finish]`: a lower limit near the end of the cut.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub finish: Option<FinishTable>,
}

/// `[method.feed_limit.finish]` ([`FinishingLimit`]).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FinishTable {
    /// From this completion on, a point is lowered only after a pass that read at most ...
    pub from_completion: f64,
    /// ... this.
    pub thrust_limit_mn: f64,
}

/// `[method.hold]` ([`Hold`]).
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct HoldTable {
    /// Each point stops at this completion.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub completion: Option<f64>,
    /// A held point is lifted this far off its floor ...
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub lift_um: Option<f64>,
    /// ... plus the arm's and handpiece's compliance at the burr times the contact force of
    /// the point's latest pass.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub compliance_um_per_mn: Option<f64>,
    /// A point at the hold completion, or at its depth floor, is kept where it is and held
    /// only once the force over it settles.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub once_force_settles: Option<bool>,
}

/// `[method.depth_floor]` ([`DepthFloor`]).
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DepthFloorTable {
    /// A point kept at its floor is released once the floor has dropped this far below its
    /// command (with `method.hold.once_force_settles`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub release_um: Option<f64>,
}

/// `[method.reading]` ([`crate::method::ReadingFilter`]).
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ReadingTable {
    /// The network's readings calibrated against the truth (the model directory's
    /// calibration file).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub calibrated: Option<bool>,
    /// Each reading weighed against the force model's (`[perception] force_model`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub weigh_force_model: Option<bool>,
    /// A point's completion rises to the median of its last this many readings (≥ 2).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub median_of: Option<usize>,
}

/// A setting of `[method]` refused: its dotted field and why.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{field}: {message}")]
pub struct MethodConfigError {
    /// The dotted field (`method.hold.completion`).
    pub field: String,
    /// What is wrong.
    pub message: String,
}

fn refused(field: impl Into<String>, message: impl Into<String>) -> MethodConfigError {
    MethodConfigError {
        field: field.into(),
        message: message.into(),
    }
}

/// Micrometres and millinewtons to SI, as every scenario field converts.
fn um(x: f64) -> f64 {
    x * 1e-6
}

fn mn(x: f64) -> f64 {
    x * 1e-3
}

/// SI back to a scenario's units, to nine decimals: the figure a file would have written, so
/// that the printed section reads back to the same rules.
fn in_units(x_si: f64, unit: f64) -> f64 {
    (x_si / unit * 1e9).round() / 1e9
}

/// The first field set in a table, for naming it in an error (the table itself when empty).
fn first_set<T: Serialize>(rule: &str, table: &T) -> String {
    let key = toml::Table::try_from(table)
        .ok()
        .and_then(|t| t.keys().next().cloned());
    match key {
        Some(key) => format!("method.{rule}.{key}"),
        None => format!("method.{rule}"),
    }
}

impl MethodConfig {
    /// A preset as it is.
    pub fn of_preset(name: &str) -> Self {
        Self {
            preset: name.to_owned(),
            without: Vec::new(),
            stop: None,
            surface: None,
            feed_limit: None,
            hold: None,
            depth_floor: None,
            reading: None,
        }
    }

    /// The composition this section describes: the preset, less the rules named in
    /// `without`, with each table's settings over the preset's. The range checks are the
    /// scenario's (on load); this refuses what cannot be composed at all.
    pub fn rules(&self) -> Result<MethodRules, MethodConfigError> {
        let mut rules = MethodRules::preset(&self.preset).ok_or_else(|| {
            refused(
                "method.preset",
                format!(
                    "unknown preset \"{}\": one of {}",
                    self.preset,
                    PRESETS.map(|p| format!("\"{p}\"")).join(", ")
                ),
            )
        })?;
        for name in &self.without {
            let had = match name.as_str() {
                "stop" => rules.stop.take().is_some(),
                "surface" => rules.surface.take().is_some(),
                "feed_limit" => rules.feed_limit.take().is_some(),
                "hold" => rules.hold.take().is_some(),
                "depth_floor" => rules.depth_floor.take().is_some(),
                _ => {
                    return Err(refused(
                        "method.without",
                        format!(
                            "unknown rule \"{name}\": one of {}",
                            RULES.map(|r| format!("\"{r}\"")).join(", ")
                        ),
                    ));
                }
            };
            if !had {
                return Err(refused(
                    "method.without",
                    format!(
                        "preset \"{}\" has no {name} rule to switch off",
                        self.preset
                    ),
                ));
            }
        }
        let absent = |rule: &str, field: String| {
            let why = if self.without.iter().any(|w| w == rule) {
                "switched off by method.without".to_owned()
            } else {
                format!("preset \"{}\" has no {rule} rule", self.preset)
            };
            refused(field, format!("is not used: {why}"))
        };
        if let Some(t) = &self.stop {
            let Some(stop) = &mut rules.stop else {
                return Err(absent("stop", first_set("stop", t)));
            };
            let fraction = t.point_fraction.unwrap_or(stop.point_fraction());
            let completion = t.completion.unwrap_or(stop.completion());
            *stop = StopRule::new(fraction, completion)
                .map_err(|e| refused(first_set("stop", t), e.to_string()))?;
        }
        if let Some(t) = &self.surface {
            let Some(surface) = &mut rules.surface else {
                return Err(absent("surface", first_set("surface", t)));
            };
            if let Some(x) = t.clearance_um {
                surface.clearance_m = um(x);
            }
        }
        if let Some(t) = &self.feed_limit {
            let Some(feed) = &mut rules.feed_limit else {
                return Err(absent("feed_limit", first_set("feed_limit", t)));
            };
            if let Some(x) = t.thrust_limit_mn {
                feed.thrust_limit_n = mn(x);
            }
            if let Some(f) = t.finish {
                feed.finish = Some(FinishingLimit {
                    from_completion: f.from_completion,
                    thrust_limit_n: mn(f.thrust_limit_mn),
                });
            }
        }
        if let Some(t) = &self.hold {
            let Some(hold) = &mut rules.hold else {
                return Err(absent("hold", first_set("hold", t)));
            };
            if let Some(x) = t.completion {
                hold.completion = x;
            }
            if let Some(x) = t.lift_um {
                hold.lift_m = um(x);
            }
            if let Some(x) = t.compliance_um_per_mn {
                // µm/mN is mm/N: 1e-3 m/N.
                hold.compliance_m_per_n = Some(x * 1e-3);
            }
            if let Some(x) = t.once_force_settles {
                hold.once_force_settles = x;
            }
        }
        if let Some(t) = &self.depth_floor {
            let Some(floor) = &mut rules.depth_floor else {
                return Err(absent("depth_floor", first_set("depth_floor", t)));
            };
            if let Some(x) = t.release_um {
                if !rules.hold.is_some_and(|h| h.once_force_settles) {
                    return Err(refused(
                        "method.depth_floor.release_um",
                        "is not used: only a hold with once_force_settles keeps points at their floor",
                    ));
                }
                floor.release_m = um(x);
            }
        }
        if let Some(t) = &self.reading {
            if let Some(x) = t.calibrated {
                rules.reading.calibrated = x;
            }
            if let Some(x) = t.weigh_force_model {
                rules.reading.weigh_force_model = x;
            }
            if t.median_of.is_some() {
                rules.reading.median_of = t.median_of;
            }
        }
        if !rules.can_end() {
            return Err(refused(
                "method.without",
                "leaves the method no way to end: keep the stop rule or the hold",
            ));
        }
        Ok(rules)
    }

    /// Checks the settings this section sets, each problem with its dotted field, and
    /// composes it; the composition when it composes.
    pub fn validate(&self, v: &mut Validator) -> Option<MethodRules> {
        let before = v.problems().len();
        let field = |name: &str| format!("method.{name}");
        if let Some(t) = &self.stop {
            if let Some(x) = t.point_fraction {
                v.fraction(&field("stop.point_fraction"), x);
            }
            if let Some(x) = t.completion {
                v.fraction(&field("stop.completion"), x);
            }
        }
        if let Some(x) = self.surface.and_then(|t| t.clearance_um) {
            v.at_least(&field("surface.clearance_um"), x, 0.0);
        }
        if let Some(t) = &self.feed_limit {
            if let Some(x) = t.thrust_limit_mn {
                v.positive(&field("feed_limit.thrust_limit_mn"), x);
            }
            if let Some(f) = t.finish {
                v.fraction(
                    &field("feed_limit.finish.from_completion"),
                    f.from_completion,
                );
                v.positive(
                    &field("feed_limit.finish.thrust_limit_mn"),
                    f.thrust_limit_mn,
                );
            }
        }
        if let Some(t) = &self.hold {
            if let Some(x) = t.completion {
                v.fraction(&field("hold.completion"), x);
            }
            if let Some(x) = t.lift_um {
                v.at_least(&field("hold.lift_um"), x, 0.0);
            }
            if let Some(x) = t.compliance_um_per_mn {
                v.at_least(&field("hold.compliance_um_per_mn"), x, 0.0);
            }
        }
        if let Some(x) = self.depth_floor.and_then(|t| t.release_um) {
            v.at_least(&field("depth_floor.release_um"), x, 0.0);
        }
        if let Some(n) = self.reading.and_then(|t| t.median_of)
            && !(2..=MAX_MEDIAN_OF).contains(&n)
        {
            v.fail(
                &field("reading.median_of"),
                format!("must lie in 2..={MAX_MEDIAN_OF} readings, got {n}"),
            );
        }
        if v.problems().len() > before {
            return None;
        }
        self.rules().map_err(|e| v.fail(&e.field, e.message)).ok()
    }

    /// This section with every setting of its composition written out: what
    /// `trepan check --print-resolved` shows. `None` when it does not compose.
    pub fn resolved(&self) -> Option<Self> {
        let rules = self.rules().ok()?;
        Some(Self {
            preset: self.preset.clone(),
            without: self.without.clone(),
            stop: rules.stop.map(|s| StopTable {
                point_fraction: Some(s.point_fraction()),
                completion: Some(s.completion()),
            }),
            surface: rules.surface.map(|s| SurfaceTable {
                clearance_um: Some(in_units(s.clearance_m, 1e-6)),
            }),
            feed_limit: rules.feed_limit.map(|f: FeedLimit| FeedLimitTable {
                thrust_limit_mn: Some(in_units(f.thrust_limit_n, 1e-3)),
                finish: f.finish.map(|f| FinishTable {
                    from_completion: f.from_completion,
                    thrust_limit_mn: in_units(f.thrust_limit_n, 1e-3),
                }),
            }),
            hold: rules.hold.map(|h: Hold| HoldTable {
                completion: Some(h.completion),
                lift_um: Some(in_units(h.lift_m, 1e-6)),
                compliance_um_per_mn: h.compliance_m_per_n.map(|c| in_units(c, 1e-3)),
                once_force_settles: Some(h.once_force_settles),
            }),
            // The release margin is a setting only where a settling hold reads it.
            depth_floor: rules.depth_floor.map(|f: DepthFloor| DepthFloorTable {
                release_um: rules
                    .hold
                    .is_some_and(|h| h.once_force_settles)
                    .then_some(in_units(f.release_m, 1e-6)),
            }),
            reading: Some(ReadingTable {
                calibrated: Some(rules.reading.calibrated),
                weigh_force_model: Some(rules.reading.weigh_force_model),
                median_of: rules.reading.median_of,
            }),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn parse(text: &str) -> MethodConfig {
        toml::from_str(text).unwrap()
    }

    #[test]
    fn a_preset_alone_is_its_rules() {
        for name in PRESETS {
            let rules = MethodConfig::of_preset(name).rules().unwrap();
            assert_eq!(rules, MethodRules::preset(name).unwrap());
        }
    }

    #[test]
    fn a_table_overrides_only_what_it_sets() {
        let config = parse(
            "preset = \"trepan\"\n[hold]\nonce_force_settles = true\nlift_um = 40.0\n\
             [feed_limit.finish]\nfrom_completion = 0.7\nthrust_limit_mn = 40.0\n",
        );
        let rules = config.rules().unwrap();
        let hold = rules.hold.unwrap();
        assert!(hold.once_force_settles);
        assert_eq!(hold.lift_m, 40.0 * 1e-6);
        assert_eq!(
            hold.completion,
            MethodRules::trepan().hold.unwrap().completion
        );
        let feed = rules.feed_limit.unwrap();
        assert_eq!(feed.thrust_limit_n, 0.15);
        assert_eq!(
            feed.finish,
            Some(FinishingLimit {
                from_completion: 0.7,
                thrust_limit_n: 0.04
            })
        );
        // What it prints resolved composes to the same rules, and so does every preset's.
        assert_eq!(config.resolved().unwrap().rules().unwrap(), rules);
        for name in PRESETS {
            let preset = MethodConfig::of_preset(name);
            let resolved = preset.resolved().unwrap();
            assert_eq!(resolved.rules(), preset.rules(), "{name}");
        }
    }

    #[test]
    fn a_setting_of_a_rule_the_composition_lacks_is_refused_with_its_field() {
        let e = parse("preset = \"paper\"\n[hold]\ncompletion = 0.9\n")
            .rules()
            .unwrap_err();
        assert_eq!(e.field, "method.hold.completion");
        assert!(
            e.message.contains("preset \"paper\" has no hold rule"),
            "{e}"
        );
        let e = parse("preset = \"trepan\"\n[stop]\ncompletion = 0.85\n")
            .rules()
            .unwrap_err();
        assert_eq!(e.field, "method.stop.completion");
        let e = parse("preset = \"trepan\"\nwithout = [\"hold\"]\n[hold]\nlift_um = 1.0\n")
            .rules()
            .unwrap_err();
        assert!(e.message.contains("switched off by method.without"), "{e}");
        // The floor's release margin is read only by a settling hold.
        let e = parse("preset = \"trepan\"\n[depth_floor]\nrelease_um = 5.0\n")
            .rules()
            .unwrap_err();
        assert_eq!(e.field, "method.depth_floor.release_um");
    }

    #[test]
    fn without_switches_off_a_rule_the_preset_has() {
        let rules = parse("preset = \"trepan\"\nwithout = [\"depth_floor\", \"feed_limit\"]\n")
            .rules()
            .unwrap();
        assert!(rules.depth_floor.is_none() && rules.feed_limit.is_none());
        assert!(rules.hold.is_some());
        for (text, says) in [
            (
                "preset = \"paper\"\nwithout = [\"hold\"]\n",
                "has no hold rule",
            ),
            (
                "preset = \"paper\"\nwithout = [\"lift\"]\n",
                "unknown rule \"lift\"",
            ),
            (
                "preset = \"paper\"\nwithout = [\"stop\"]\n",
                "no way to end",
            ),
        ] {
            let e = parse(text).rules().unwrap_err();
            assert_eq!(e.field, "method.without", "{text}");
            assert!(e.message.contains(says), "{text}: {e}");
        }
        let e = parse("preset = \"stereo\"\n").rules().unwrap_err();
        assert_eq!(e.field, "method.preset");
    }

    #[test]
    fn out_of_range_settings_are_named() {
        let config = parse(
            "preset = \"trepan\"\n[hold]\ncompletion = 1.5\n[reading]\nmedian_of = 1\n\
             [feed_limit]\nthrust_limit_mn = 0.0\n",
        );
        let mut v = Validator::default();
        assert_eq!(config.validate(&mut v), None);
        let fields: Vec<&str> = v.problems().iter().map(|p| p.field.as_str()).collect();
        assert_eq!(
            fields,
            [
                "method.feed_limit.thrust_limit_mn",
                "method.hold.completion",
                "method.reading.median_of"
            ]
        );
    }
}
