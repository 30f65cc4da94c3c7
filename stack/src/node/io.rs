//! The sensors' and actuators' UDP backends as `[io]` configures them:
//! each end of the I/O link bound with its config key named, and the
//! link's clock. The backends themselves live in their crates
//! (`sensors::udp`, `actuators::udp`, `sensors::replay`).

use iolink::{Link, LinkClock};

/// The clock `[io]` describes, for a run whose zero is `epoch_ns`.
pub fn link_clock(io: &crate::config::IoConfig, epoch_ns: u64) -> LinkClock {
    LinkClock {
        epoch_ns,
        shared: io.shared_clock,
    }
}

/// Binds one end of the I/O link at `local` (the config key `key`),
/// accepting datagrams only from `peer`; an error names the key and the
/// address.
pub fn bind<I, O>(
    key: &str,
    local: std::net::SocketAddr,
    peer: std::net::SocketAddr,
    max_age_ns: u64,
) -> anyhow::Result<Link<I, O>> {
    use anyhow::Context;
    Link::bind(local, peer, max_age_ns).with_context(|| format!("binding `{key}` = {local}"))
}
