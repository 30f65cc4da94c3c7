//! The one configuration file as the app reads it: the stack's sections
//! ([`stack::config::Config`]) and the jobs' own (`[campaign]`, `[bench]`,
//! `[envelope]`, whose types live with those jobs). Every field has the
//! project's baseline as its default, unknown keys are errors, and values
//! are checked against their physical range after parsing.
//!
//! [`Config`] dereferences to the stack's part, so a job hands `&cfg`
//! straight to the stack.

use crate::bench::config::BenchConfig;
use crate::campaign::config::CampaignConfig;
use crate::envelope::config::EnvelopeConfig;
use rt_core::param::ParamError;
use serde::{Deserialize, Serialize};
use stack::config::{document, from_document, SECTIONS};
use std::ops::{Deref, DerefMut};
use std::path::Path;

pub use stack::config::{
    ConfigError, IoBackend, IoConfig, IoPeer, LaunchConfig, RecordingConfig, RunConfig,
    TrackConfig, MAX_ROWS,
};

/// The stack's part of the file.
pub type StackConfig = stack::config::Config;

/// The jobs' sections, as they are spelled in the file.
const JOB_SECTIONS: [&str; 3] = ["campaign", "bench", "envelope"];

/// Everything a run and the jobs around it need.
#[derive(Debug, Clone, PartialEq, Default, Serialize)]
pub struct Config {
    /// The stack: scenario, vehicle, nodes, process mode, recording, I/O.
    #[serde(flatten)]
    pub stack: StackConfig,
    /// The jobs' own sections.
    #[serde(flatten)]
    pub jobs: Jobs,
}

/// `[campaign]`, `[bench]` and `[envelope]`.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case", deny_unknown_fields, default)]
pub struct Jobs {
    /// Fault campaigns: budgets and onsets.
    pub campaign: CampaignConfig,
    /// Latency benchmark (`railsteer bench`): its verdict.
    pub bench: BenchConfig,
    /// The operating envelope `railsteer analyze envelope` judges the loop
    /// over.
    pub envelope: EnvelopeConfig,
}

impl Deref for Config {
    type Target = StackConfig;

    fn deref(&self) -> &StackConfig {
        &self.stack
    }
}

impl DerefMut for Config {
    fn deref_mut(&mut self) -> &mut StackConfig {
        &mut self.stack
    }
}

impl Config {
    /// Reads, parses and validates a config file.
    pub fn load(path: &Path) -> Result<Self, ConfigError> {
        let text = std::fs::read_to_string(path).map_err(|error| ConfigError::Read {
            what: "config file",
            path: path.to_path_buf(),
            error,
        })?;
        Self::parse(&text, path)
    }

    /// Parses and validates config text; `path` only names it in errors.
    /// The jobs' sections are taken out of the document and the rest is
    /// the stack's, each part deserialised with its own unknown-key check.
    pub fn parse(text: &str, path: &Path) -> Result<Self, ConfigError> {
        let doc = document(text, path)?;
        let span = doc.span();
        let (jobs, rest): (Vec<_>, Vec<_>) = doc
            .into_inner()
            .into_iter()
            .partition(|(k, _)| JOB_SECTIONS.contains(&k.get_ref().as_ref()));
        let part =
            |entries: Vec<_>| toml::Spanned::new(span.clone(), entries.into_iter().collect());
        let stack = from_document(part(rest), text, path).map_err(name_every_section)?;
        let jobs = from_document(part(jobs), text, path)?;
        let cfg = Config { stack, jobs };
        cfg.validate(path)?;
        Ok(cfg)
    }

    /// The built-in defaults (the baseline run), validated.
    pub fn baseline() -> Self {
        let cfg = Self::default();
        cfg.validate(Path::new("<defaults>"))
            .expect("the built-in defaults are valid");
        cfg
    }

    /// Checks every value against its range.
    pub fn validate(&self, path: &Path) -> Result<(), ConfigError> {
        self.stack.validate(path)?;
        let range = |error: ParamError| ConfigError::Range {
            path: path.to_path_buf(),
            error,
        };
        self.jobs.campaign.validate("campaign").map_err(range)?;
        self.jobs.bench.validate("bench").map_err(range)?;
        self.jobs.envelope.validate("envelope").map_err(range)?;
        Ok(())
    }

    /// The whole configuration as TOML, loadable with `--config`.
    pub fn to_toml(&self) -> String {
        toml::to_string(self).expect("a config always serialises")
    }
}

/// An unknown top-level key, found in the stack's part, is offered every
/// section of the file, the jobs' too.
fn name_every_section(e: ConfigError) -> ConfigError {
    match e {
        ConfigError::Parse { path, key, message } if !key.contains('.') => {
            let message = match message.rfind(", expected one of ") {
                Some(at) if message[..at].contains("unknown field") => {
                    let all: Vec<String> = SECTIONS
                        .iter()
                        .chain(&JOB_SECTIONS)
                        .map(|s| format!("`{s}`"))
                        .collect();
                    format!("{}, expected one of {}", &message[..at], all.join(", "))
                }
                _ => message,
            };
            ConfigError::Parse { path, key, message }
        }
        e => e,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn parse(text: &str) -> Result<Config, ConfigError> {
        Config::parse(text, Path::new("test.toml"))
    }

    /// "A config file needs only the keys it changes": any one key of any
    /// table, given alone at its default value, leaves the whole config
    /// the baseline. A table whose container default is not its parent's
    /// default for it (a node's real-time set-up, a law's gains) would
    /// reset the keys left out to that container default instead.
    #[test]
    fn any_one_key_given_at_its_default_leaves_the_config_the_baseline() {
        let base = Config::baseline();
        let text = base.to_toml();
        let mut table: Option<String> = Some(String::new());
        let mut tried = 0;
        let mut wrong = Vec::new();
        for line in text.lines() {
            if line.starts_with("[[") {
                // An array of tables is given whole (the track's segments).
                table = None;
                continue;
            }
            if let Some(t) = line.strip_prefix('[') {
                table = Some(t.trim_end_matches(']').to_string());
                continue;
            }
            let (Some(t), Some((key, _))) = (&table, line.split_once(" = ")) else {
                continue;
            };
            let one = if t.is_empty() {
                format!("{line}\n")
            } else {
                format!("[{t}]\n{line}\n")
            };
            tried += 1;
            match parse(&one) {
                Ok(cfg) if cfg == base => {}
                Ok(cfg) => {
                    let got = cfg.to_toml();
                    let changed: Vec<_> = got
                        .lines()
                        .zip(text.lines())
                        .filter(|(a, b)| a != b)
                        .map(|(a, _)| a.to_string())
                        .collect();
                    wrong.push(format!("[{t}] {key}: {changed:?}"));
                }
                Err(e) => wrong.push(format!("[{t}] {key}: {e}")),
            }
        }
        assert!(tried > 200, "only {tried} keys found");
        assert!(wrong.is_empty(), "{}", wrong.join("\n"));
    }

    #[test]
    fn empty_file_is_the_baseline_and_the_whole_file_round_trips() {
        let cfg = parse("").unwrap();
        assert_eq!(cfg, Config::baseline());
        let mut changed = cfg.clone();
        changed.jobs.bench.percentile = 99.0;
        changed.stack.run.speed_kmh = 40.0;
        assert_eq!(parse(&changed.to_toml()).unwrap(), changed);
    }

    #[test]
    fn a_jobs_section_and_the_stacks_are_read_from_one_file() {
        let cfg = parse("[run]\nspeed-kmh = 40.0\n[bench]\npercentile = 99.0\n").unwrap();
        assert_eq!(cfg.run.speed_kmh, 40.0);
        assert_eq!(cfg.jobs.bench.percentile, 99.0);
    }

    #[test]
    fn an_unknown_key_in_a_jobs_section_is_named_with_its_line() {
        let msg = parse("[bench]\nfoo = 1\n").unwrap_err().to_string();
        assert!(msg.contains("`bench.foo`"), "{msg}");
        assert!(msg.contains("line 2"), "{msg}");
    }

    #[test]
    fn an_unknown_section_is_offered_every_section_of_the_file() {
        let msg = parse("[controler]\nkind = \"paper\"\n")
            .unwrap_err()
            .to_string();
        assert!(msg.contains("unknown field `controler`"), "{msg}");
        assert!(msg.contains("line 1"), "{msg}");
        for s in SECTIONS.iter().chain(&JOB_SECTIONS) {
            assert!(msg.contains(&format!("`{s}`")), "{s}: {msg}");
        }
    }

    #[test]
    fn a_stack_key_keeps_its_line_and_a_jobs_range_is_checked() {
        let msg = parse("[run]\nspeed-kmh = \"x\"\n").unwrap_err().to_string();
        assert!(
            msg.contains("`run.speed-kmh`") && msg.contains("line 2"),
            "{msg}"
        );
        let msg = parse("[bench]\npercentile = 120.0\n")
            .unwrap_err()
            .to_string();
        assert!(msg.contains("bench.percentile"), "{msg}");
    }
}
