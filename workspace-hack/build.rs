//! Empty: it makes cargo compile this crate's `[build-dependencies]`, whose
//! only purpose is their features (see `Cargo.toml`).

fn main() {}
