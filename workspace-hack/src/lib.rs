//! No code. See this crate's `Cargo.toml`: it only unifies the features of
//! shared dependencies between the default members' build and the
//! workspace's test build.
