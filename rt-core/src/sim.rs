//! Simulation mode: every node in one thread, stepped in a fixed order each
//! tick on a simulated clock.
//!
//! Deterministic by construction: one thread, a fixed order, no wall clock.
//! The same nodes with the same seeds give bit-identical output.

use crate::clock::{Clock, SimClock};
use crate::node::Node;

/// Steps nodes in the order they were added, once per tick.
pub struct SimRuntime<'a> {
    clock: SimClock,
    period_ns: u64,
    tick: u64,
    nodes: Vec<&'a mut dyn Node>,
}

impl<'a> SimRuntime<'a> {
    /// A runtime with a tick of `period_ns`, starting at time zero.
    pub fn new(period_ns: u64) -> Self {
        assert!(period_ns > 0, "a tick must last some time");
        Self {
            clock: SimClock::new(0),
            period_ns,
            tick: 0,
            nodes: Vec::new(),
        }
    }

    /// Adds a node; nodes are stepped in the order they were added.
    pub fn add(&mut self, node: &'a mut dyn Node) -> &mut Self {
        self.nodes.push(node);
        self
    }

    /// The tick about to be stepped (ticks done so far).
    pub fn tick(&self) -> u64 {
        self.tick
    }

    /// The simulated time of the tick about to be stepped.
    pub fn now_ns(&self) -> u64 {
        self.clock.now_ns()
    }

    /// The names of the nodes, in stepping order.
    pub fn order(&self) -> Vec<&'static str> {
        self.nodes.iter().map(|n| n.name()).collect()
    }

    /// Steps every node once at the current time, then advances the clock.
    pub fn step(&mut self) {
        let now = self.clock.now_ns();
        for node in self.nodes.iter_mut() {
            node.step(now);
        }
        self.tick += 1;
        self.clock.advance(self.period_ns);
    }

    /// Runs `ticks` ticks, calling `after_tick(tick, now_ns)` after each with
    /// the tick just stepped and its time.
    pub fn run(&mut self, ticks: u64, mut after_tick: impl FnMut(u64, u64)) {
        for _ in 0..ticks {
            let (tick, now) = (self.tick, self.clock.now_ns());
            self.step();
            after_tick(tick, now);
        }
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
        rt.add(&mut a).add(&mut b);
        assert_eq!(rt.order(), vec!["a", "b"]);
        let mut seen = Vec::new();
        rt.run(2, |tick, now| seen.push((tick, now)));
        assert_eq!(seen, vec![(0, 0), (1, 1_000_000)]);
        assert_eq!(
            *log.borrow(),
            vec![("a", 0), ("b", 0), ("a", 1_000_000), ("b", 1_000_000)]
        );
        assert_eq!(rt.tick(), 2);
        assert_eq!(rt.now_ns(), 2_000_000);
    }
}
