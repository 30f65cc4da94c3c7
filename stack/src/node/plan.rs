//! A fault plan inside a node's process: the plant tick the node knows,
//! and the executor's gate that silences the node or makes it late.
//! Data faults go through the graph's fault tap on what the node
//! publishes; killing and freezing are the launcher's signals.

use crate::config::Config;
use crate::faults::{FaultKind, Injector, Target};
use rt_core::exec::Gate;
use rt_core::ipc::IpcSubscriber;
use rt_core::msg::{LaunchControl, PlantTruth};
use rt_core::port::Subscriber;
use rt_core::NodeKind;
use std::cell::{Cell, RefCell};
use std::rc::Rc;

/// Whether node `kind`'s fault plan runs on plant time read from the
/// plant's truth: the plant; the simulated sensors and actuators, which
/// read it anyway; and the controller wherever a simulated plant runs (the
/// truth is its plan's clock only, so an inverted or oscillating output
/// starts on its plant tick, as in the simulation, not up to a launcher
/// period late). Behind an I/O link (or replaying, for the sensors) the
/// others learn plant time from the launcher.
pub(crate) fn truth_timed(kind: NodeKind, cfg: &Config) -> bool {
    use crate::config::IoBackend;
    match kind {
        NodeKind::Plant => true,
        NodeKind::Sensors => cfg.io.backend == IoBackend::Sim,
        NodeKind::Actuators | NodeKind::Controller => cfg.io.backend != IoBackend::Udp,
        NodeKind::Supervisor => false,
    }
}

/// The executor's gate for a fault plan: before each step it brings the
/// node's plant tick up to date (from the truth the node reads, or from
/// the launcher's control sample) and says whether the plan silences the
/// node now (it publishes nothing) or makes it late. Killing and freezing
/// are the launcher's (signals).
pub(crate) fn fault_gate(
    kind: NodeKind,
    cfg: &Config,
    inj: Rc<RefCell<Injector>>,
    plant_tick: Rc<Cell<u64>>,
    mut time_source: Option<IpcSubscriber<PlantTruth>>,
) -> impl FnMut(&LaunchControl) -> Gate + 'static {
    let tick_ns = cfg.run.tick_us * 1000;
    let from_control = !truth_timed(kind, cfg);
    move |control| {
        if from_control {
            plant_tick.set(control.plant_time_ns / tick_ns);
        }
        if let Some(t) = time_source.as_mut().and_then(|s| s.latest()) {
            plant_tick.set(t.sim_time_ns / tick_ns);
        }
        let mut inj = inj.borrow_mut();
        let tick = plant_tick.get();
        inj.advance(tick, control.position_m);
        let mut gate = Gate::Run;
        for f in inj.acting_now(tick) {
            if f.target != Target::Node(kind) {
                continue;
            }
            match f.kind {
                FaultKind::StopsPublishing => return Gate::Skip,
                FaultKind::Late => gate = Gate::Late((f.value * 1e6) as u64),
                _ => {}
            }
        }
        gate
    }
}
