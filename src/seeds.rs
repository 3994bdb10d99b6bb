//! The roles of the scenario seeds (`experiments/seeds.toml`): which seed trains the networks,
//! which chooses their epochs, which fits calibrations and settings, which validates and which
//! tests. A model's recorded data ([`trepan_net::provenance`]) must come from seeds of the
//! role it was used in.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use serde::Deserialize;
use trepan_net::provenance::{ModelData, Role};

/// Where a checkout keeps the seeds' roles, from its root.
pub const SEEDS_FILE: &str = "experiments/seeds.toml";

/// What a seed is for.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum SeedRole {
    /// Frames a network learns from.
    Train,
    /// Frames its epochs are chosen on.
    Select,
    /// Trials calibrations and settings are fitted on.
    Calibrate,
    /// Batches that compare methods.
    Validate,
    /// Read once per frozen release.
    Test,
    /// Everything before the roles were written down: any use, all of it in-sample.
    Legacy,
}

impl SeedRole {
    /// The role's name, as `experiments/seeds.toml` writes it.
    pub fn name(self) -> &'static str {
        match self {
            SeedRole::Train => "train",
            SeedRole::Select => "select",
            SeedRole::Calibrate => "calibrate",
            SeedRole::Validate => "validate",
            SeedRole::Test => "test",
            SeedRole::Legacy => "legacy",
        }
    }
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct File {
    seed: Vec<Entry>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct Entry {
    seed: u64,
    role: SeedRole,
}

/// Why the seed table could not be read.
#[derive(Debug, thiserror::Error)]
pub enum SeedsError {
    /// The file could not be read.
    #[error("cannot read {}: {source}", path.display())]
    Io {
        /// The file.
        path: PathBuf,
        /// The cause.
        source: std::io::Error,
    },
    /// The file is not a seed table.
    #[error("{} is not a seed table: {source}", path.display())]
    Format {
        /// The file.
        path: PathBuf,
        /// The cause.
        source: toml::de::Error,
    },
    /// A seed is given two roles, or one twice.
    #[error("{}: seed {seed} is listed twice", path.display())]
    Twice {
        /// The file.
        path: PathBuf,
        /// The seed.
        seed: u64,
    },
}

/// The seeds and their roles.
#[derive(Debug, Clone)]
pub struct SeedRoles(BTreeMap<u64, SeedRole>);

impl SeedRoles {
    /// Reads `path` (`experiments/seeds.toml`); a seed listed twice is an error.
    pub fn load(path: &Path) -> Result<Self, SeedsError> {
        let text = std::fs::read_to_string(path).map_err(|source| SeedsError::Io {
            path: path.to_path_buf(),
            source,
        })?;
        let file: File = toml::from_str(&text).map_err(|source| SeedsError::Format {
            path: path.to_path_buf(),
            source,
        })?;
        let mut roles = BTreeMap::new();
        for e in file.seed {
            if roles.insert(e.seed, e.role).is_some() {
                return Err(SeedsError::Twice {
                    path: path.to_path_buf(),
                    seed: e.seed,
                });
            }
        }
        Ok(Self(roles))
    }

    /// The role of `seed`, if listed.
    pub fn role(&self, seed: u64) -> Option<SeedRole> {
        self.0.get(&seed).copied()
    }

    /// What in `data` uses a seed outside its role: one line each.
    pub fn violations(&self, data: &ModelData) -> Vec<String> {
        data.ranges()
            .filter_map(|(role, range)| {
                let wanted = match role {
                    Role::Train => SeedRole::Train,
                    Role::Select => SeedRole::Select,
                    Role::Calibrate => SeedRole::Calibrate,
                };
                match self.role(range.seed) {
                    Some(r) if r == wanted || r == SeedRole::Legacy => None,
                    Some(r) => Some(format!("{} data from {range}, a {r:?} seed", role.name())),
                    None => Some(format!(
                        "{} data from {range}, a seed with no role",
                        role.name()
                    )),
                }
            })
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use trepan_net::provenance::DataRange;

    fn roles() -> SeedRoles {
        SeedRoles::load(&Path::new(env!("CARGO_MANIFEST_DIR")).join(SEEDS_FILE))
            .expect("experiments/seeds.toml")
    }

    #[test]
    fn every_shipped_model_records_its_data_from_seeds_in_their_roles() {
        let roles = roles();
        let models = Path::new(env!("CARGO_MANIFEST_DIR")).join("assets/models");
        let mut checked = 0;
        for entry in std::fs::read_dir(&models).unwrap() {
            let dir = entry.unwrap().path();
            if !dir.join("model.bpk").exists() {
                continue; // the force model is trained on synthetic signals, not trials
            }
            let data = ModelData::read(&dir)
                .unwrap()
                .unwrap_or_else(|| panic!("{} has no data.json", dir.display()));
            assert!(
                !data.train.is_empty(),
                "{}: no training data recorded",
                dir.display()
            );
            assert_eq!(
                roles.violations(&data),
                Vec::<String>::new(),
                "{}",
                dir.display()
            );
            checked += 1;
        }
        assert!(checked >= 4, "{checked} models checked");
    }

    #[test]
    fn a_range_on_a_seed_of_another_role_is_a_violation() {
        let roles = roles();
        let range = |seed| DataRange {
            scenario: "scenarios/paper-egg.toml".into(),
            seed,
            trials: [0, 10],
        };
        let mut data = ModelData::default();
        data.add(Role::Train, range(202601));
        data.add(Role::Select, range(202602));
        assert!(roles.violations(&data).is_empty());
        data.add(Role::Train, range(202605));
        data.add(Role::Calibrate, range(99));
        let found = roles.violations(&data);
        assert_eq!(found.len(), 2, "{found:?}");
        assert!(found[0].contains("Test seed"), "{found:?}");
        assert!(found[1].contains("no role"), "{found:?}");
    }

    #[test]
    fn a_seed_listed_twice_is_refused() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("seeds.toml");
        std::fs::write(
            &path,
            "[[seed]]\nseed = 1\nrole = \"train\"\n[[seed]]\nseed = 1\nrole = \"test\"\n",
        )
        .unwrap();
        let e = SeedRoles::load(&path).unwrap_err();
        assert!(matches!(e, SeedsError::Twice { seed: 1, .. }), "{e}");
        assert!(e.to_string().contains("seed 1 is listed twice"), "{e}");
    }
}
