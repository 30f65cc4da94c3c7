//! Helpers shared by the system tests (the tests themselves are in
//! `tests/`).

use railsteer::config::Config;
use std::path::Path;

/// Parses a config text in the test, failing with the error's message.
pub fn config(text: &str) -> Config {
    Config::parse(text, Path::new("test.toml")).unwrap_or_else(|e| panic!("{e}"))
}
