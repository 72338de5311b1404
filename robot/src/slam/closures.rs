//! Loop closures solved off the control cycle: what a main loop runs beside the node.
//!
//! With `localise.keyframes.off_cycle`, a loop found at a keyframe leaves the cycle as
//! [`Outputs::loop_work`](crate::Outputs): the pose graph with its loop edge, to optimise,
//! and the keyframes, to project the grid again from. [`Closures`] takes it; when its
//! result is ready, the next cycle's inputs name it (`Inputs::adopt_loop`, which a
//! recording keeps) and carry it (`Inputs::solved_loop`, which it does not: a replay solves
//! the same job itself, to the same result), and the node adopts it at the revolution
//! after. The cycle meanwhile goes on at its own pace: registration, the guard and the MPC
//! do not wait on a closure.
//!
//! Two ways to solve: a worker thread (`conav robot`, `conav sim`: the result adopted when
//! it is ready, whenever that is), or in the main loop a given number of cycles after it
//! was found (the simulator's tests: the same cycle every run).

use std::sync::mpsc::{channel, Receiver, Sender};
use std::sync::Arc;

use super::lidar_odometry::{ClosureDone, ClosureWork, Handed};
use crate::cycle::{Inputs, Outputs};

pub enum Closures {
    /// A thread solves each closure as it comes.
    Worker {
        jobs: Sender<Handed<ClosureWork>>,
        done: Receiver<Handed<ClosureDone>>,
    },
    /// Each closure is handed back `cycles` cycles after it was found, unsolved (the node
    /// solves it then, in that cycle).
    After {
        cycles: u32,
        pending: Option<(u64, u32)>,
    },
}

impl Closures {
    /// A worker thread, which ends when this is dropped.
    pub fn worker() -> std::io::Result<Self> {
        let (jobs, inbox) = channel::<Handed<ClosureWork>>();
        let (outbox, done) = channel();
        std::thread::Builder::new()
            .name("conav-closures".into())
            .spawn(move || {
                while let Ok(work) = inbox.recv() {
                    if outbox.send(Handed(Arc::new(work.0.solve()))).is_err() {
                        break;
                    }
                }
            })?;
        Ok(Closures::Worker { jobs, done })
    }

    /// Each closure handed back `cycles` cycles after it was found.
    pub fn after(cycles: u32) -> Self {
        Closures::After {
            cycles,
            pending: None,
        }
    }

    /// Before a cycle: names (and carries) the closure that is ready, if one is.
    pub fn hand_in(&mut self, inputs: &mut Inputs) {
        match self {
            Closures::Worker { done, .. } => {
                if let Ok(d) = done.try_recv() {
                    inputs.adopt_loop = Some(d.0.solved.id);
                    inputs.solved_loop = Some(d);
                }
            }
            Closures::After { pending, .. } => {
                if let Some((id, left)) = pending {
                    if *left == 0 {
                        inputs.adopt_loop = Some(*id);
                        *pending = None;
                    } else {
                        *left -= 1;
                    }
                }
            }
        }
    }

    /// After a cycle: takes the closure it found, if it found one.
    pub fn take(&mut self, out: &Outputs) {
        let Some(work) = &out.loop_work else {
            return;
        };
        match self {
            Closures::Worker { jobs, .. } => {
                // A worker that is gone leaves the closure out: the map goes on without it.
                let _ = jobs.send(work.clone());
            }
            Closures::After { cycles, pending } => *pending = Some((work.0.id(), *cycles)),
        }
    }
}
