//! The real-time main loop: one cycle per period against the wall clock.
//!
//! A main loop is the only place that knows about time passing: it stamps the cycle (the
//! chair's clock or the simulator's), hands the node what the bus received, publishes what
//! the node produced and sleeps until the next period. On a real chair the cycle is
//! `conav_robot::cycle(&mut node, &mut hal, commands)`; in `conav sim` it is the harness's
//! step, and `speed` runs simulated time faster or slower than the wall clock.
//!
//! Between cycles a real chair's loop waits in [`Runner::wait`]: a command that arrives is
//! answered at once (the node's `answer`, sent to the drive) and kept for the next cycle,
//! which takes it as it would have, so a rider's stick reaches the wheels without waiting
//! up to a period for the cycle.

use std::time::Duration;

use conav_protocol::Command;
use conav_robot::Outputs;
use tokio::time::Instant;

use crate::riders::Riders;
use crate::{Bus, BusError};

pub struct Runner {
    period_s: f64,
    speed: f64,
    start: Instant,
    cycles: u64,
    /// Commands that arrived and were answered since the last cycle, in order.
    early: Vec<Command>,
    /// The riders' blends: handed to each `cmd/rider`, kept as the node learns them.
    riders: Riders,
}

impl Runner {
    /// A loop of `period_s` cycles, `speed` simulated seconds per wall-clock second (1 on a
    /// real chair).
    pub fn new(period_s: f64, speed: f64) -> Self {
        Self {
            period_s,
            speed,
            start: Instant::now(),
            cycles: 0,
            early: Vec::new(),
            riders: Riders::in_memory(),
        }
    }

    /// Keeps the riders' blends in `riders` (a file) rather than for this process only.
    pub fn with_riders(self, riders: Riders) -> Self {
        Self { riders, ..self }
    }

    /// One cycle: the commands that arrived (rejections already published as events) into
    /// `cycle`, its outputs onto the bus.
    pub async fn tick(
        &mut self,
        bus: &mut Bus,
        now_s: f64,
        cycle: impl FnOnce(Vec<Command>) -> Outputs,
    ) -> Result<Outputs, BusError> {
        let inbox = bus.take_commands(now_s).await?;
        let mut commands = std::mem::take(&mut self.early);
        commands.extend(inbox.commands);
        for c in &mut commands {
            self.riders.fill(c);
        }
        let out = cycle(commands);
        if let Some((rider, blend)) = &out.keep_blend {
            if let Err(e) = self.riders.keep(rider, *blend) {
                tracing::warn!("{e}: the blend learned for {rider} is kept in memory only");
            }
        }
        bus.publish(&out).await?;
        self.cycles += 1;
        Ok(out)
    }

    /// Waits until the next cycle is due. Each command that arrives meanwhile is handed to
    /// `answer` with the time `now` gives when it is taken (rejections already published),
    /// and kept for the next cycle.
    pub async fn wait(
        &mut self,
        bus: &Bus,
        now: impl Fn() -> f64,
        mut answer: impl FnMut(f64, &Command),
    ) -> Result<(), BusError> {
        let due = self.next_deadline();
        loop {
            tokio::select! {
                _ = tokio::time::sleep_until(due) => return Ok(()),
                _ = bus.arrival() => {
                    let at = now();
                    for command in bus.take_commands(at).await?.commands {
                        answer(at, &command);
                        self.early.push(command);
                    }
                }
            }
        }
    }

    /// When the next cycle is due.
    pub fn next_deadline(&self) -> Instant {
        let elapsed_s = self.cycles as f64 * self.period_s / self.speed;
        self.start + Duration::from_secs_f64(elapsed_s)
    }
}
