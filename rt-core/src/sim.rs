//! Simulation mode: every node in one thread, stepped in a fixed order each
//! tick on a simulated clock.
//!
//! Deterministic by construction: one thread, a fixed order, no wall clock.
//! The same nodes with the same seeds give bit-identical output.

use crate::clock::{Clock, SimClock};
use crate::node::Node;

/// The simulated clock and tick counter that step a fixed list of nodes.
///
/// The runtime does not own the nodes: the caller hands it the same slice,
/// in the same order, every tick, and can look at any node between ticks
/// (which is how recorders read the plant without a topic of their own).
#[derive(Debug)]
pub struct SimRuntime {
    clock: SimClock,
    period_ns: u64,
    tick: u64,
}

impl SimRuntime {
    /// A runtime with a tick of `period_ns`, starting at time zero.
    pub fn new(period_ns: u64) -> Self {
        assert!(period_ns > 0, "a tick must last some time");
        Self {
            clock: SimClock::new(0),
            period_ns,
            tick: 0,
        }
    }

    /// Ticks done so far (the index of the tick about to be stepped).
    pub fn tick(&self) -> u64 {
        self.tick
    }

    /// The simulated time of the tick about to be stepped.
    pub fn now_ns(&self) -> u64 {
        self.clock.now_ns()
    }

    /// The tick period.
    pub fn period_ns(&self) -> u64 {
        self.period_ns
    }

    /// Steps every node once, in slice order, at the current time, then
    /// advances the clock by one period.
    pub fn step(&mut self, nodes: &mut [&mut dyn Node]) {
        self.step_some(nodes, |_| true);
    }

    /// One tick in which only the nodes for whose index `runs` says yes
    /// are stepped (a node killed, frozen or late in a fault plan).
    pub fn step_some(&mut self, nodes: &mut [&mut dyn Node], runs: impl Fn(usize) -> bool) {
        let now = self.clock.now_ns();
        for (i, node) in nodes.iter_mut().enumerate() {
            if runs(i) {
                node.step(now);
            }
        }
        self.tick += 1;
        self.clock.advance(self.period_ns);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::cell::RefCell;
    use std::rc::Rc;

    struct Probe {
        name: &'static str,
        log: Rc<RefCell<Vec<(&'static str, u64)>>>,
    }

    impl Node for Probe {
        fn name(&self) -> &'static str {
            self.name
        }
        fn step(&mut self, now_ns: u64) {
            self.log.borrow_mut().push((self.name, now_ns));
        }
    }

    #[test]
    fn nodes_step_in_order_at_the_tick_time() {
        let log = Rc::new(RefCell::new(Vec::new()));
        let mut a = Probe {
            name: "a",
            log: Rc::clone(&log),
        };
        let mut b = Probe {
            name: "b",
            log: Rc::clone(&log),
        };
        let mut rt = SimRuntime::new(1_000_000);
        let mut seen = Vec::new();
        for _ in 0..2 {
            seen.push((rt.tick(), rt.now_ns()));
            rt.step(&mut [&mut a, &mut b]);
        }
        assert_eq!(seen, vec![(0, 0), (1, 1_000_000)]);
        assert_eq!(
            *log.borrow(),
            vec![("a", 0), ("b", 0), ("a", 1_000_000), ("b", 1_000_000)]
        );
        assert_eq!(rt.tick(), 2);
        assert_eq!(rt.now_ns(), 2_000_000);
    }
}
