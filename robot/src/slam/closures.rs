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
//! it is ready, whenever that is; should the thread die, its closure is handed back for the
//! node to solve in the cycle), or in the main loop a given number of cycles after it was
//! found (the simulator's tests: the same cycle every run).

use std::sync::mpsc::{channel, Receiver, Sender, TryRecvError};
use std::sync::Arc;

use super::lidar_odometry::{ClosureDone, ClosureWork, Handed};
use crate::cycle::{Inputs, Outputs};

pub enum Closures {
    /// A thread solves each closure as it comes. `out`: the one it has; should the thread
    /// be gone, that one is handed back unsolved (the node solves it in the cycle) rather
    /// than left out for ever.
    Worker {
        jobs: Sender<Handed<ClosureWork>>,
        done: Receiver<Handed<ClosureDone>>,
        out: Option<u64>,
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
        Ok(Closures::Worker {
            jobs,
            done,
            out: None,
        })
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
            Closures::Worker { done, out, .. } => match done.try_recv() {
                Ok(d) => {
                    inputs.adopt_loop = Some(d.0.solved.id);
                    inputs.solved_loop = Some(d);
                    *out = None;
                }
                Err(TryRecvError::Disconnected) => inputs.adopt_loop = out.take(),
                Err(TryRecvError::Empty) => {}
            },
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
            Closures::Worker { jobs, out, .. } => {
                // Sent or not, it is out: a worker that is gone hands it back unsolved.
                let _ = jobs.send(work.clone());
                *out = Some(work.0.id());
            }
            Closures::After { cycles, pending } => *pending = Some((work.0.id(), *cycles)),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_closure_handed_back_after_its_cycles_and_a_dead_workers_handed_back_unsolved() {
        let mut after = Closures::after(2);
        let mut inputs = Inputs::default();
        after.hand_in(&mut inputs);
        assert_eq!(inputs.adopt_loop, None, "nothing out");
        if let Closures::After { pending, .. } = &mut after {
            *pending = Some((4, 2));
        }
        for _ in 0..2 {
            after.hand_in(&mut inputs);
            assert_eq!(inputs.adopt_loop, None);
        }
        after.hand_in(&mut inputs);
        assert_eq!(inputs.adopt_loop, Some(4), "two cycles after");

        // A worker whose thread is gone: the closure it had comes back for the cycle to solve.
        let (jobs, _) = channel();
        let (_, done) = channel();
        let mut dead = Closures::Worker {
            jobs,
            done,
            out: Some(9),
        };
        let mut inputs = Inputs::default();
        dead.hand_in(&mut inputs);
        assert_eq!(
            (inputs.adopt_loop, inputs.solved_loop.is_none()),
            (Some(9), true)
        );
        let mut inputs = Inputs::default();
        dead.hand_in(&mut inputs);
        assert_eq!(inputs.adopt_loop, None, "once");
    }
}
