//! The overlapped learner (`overlap`): each training phase runs on a second thread while the
//! environment steps of the next stretch are taken, acting with a copy of the weights from
//! before that phase. The stretch's transitions reach the replay buffer only after the phase,
//! so what it samples depends on the step count alone, never on the threads' timing.

use std::time::Instant;

use super::network::QNetwork;
use super::{Actor, Dqn, DqnError, Result};

/// A training phase that ran: its mean TD loss and the seconds its gradient steps took.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Phase {
    pub loss: f32,
    pub seconds: f64,
}

impl Dqn {
    /// Lends `act` the actor for one stretch of environment steps (none of which trains)
    /// while the training phase [`Dqn::learn_if_due`] left pending runs alongside on a
    /// second thread, then joins it. Returns what `act` returned and the phase, if one ran.
    /// Without `overlap` nothing is ever pending and `act` simply runs.
    pub fn act_while_learning<R>(
        &mut self,
        act: impl FnOnce(&mut Actor<'_>) -> R,
    ) -> Result<(R, Option<Phase>)> {
        let pending = std::mem::take(&mut self.pending_gradient_steps);
        if let Some(t) = self.trace.as_mut() {
            t.phases
                .push((self.steps, self.gradient_steps, self.target_updates));
        }
        if pending > 0 {
            self.copy_for_acting()?;
        }
        let (mut learner, mut actor) = self.split(pending > 0);
        let (acted, job) = std::thread::scope(|s| {
            let job = (pending > 0).then(|| {
                s.spawn(move || {
                    let t = Instant::now();
                    (learner.train(pending), t.elapsed().as_secs_f64())
                })
            });
            let acted = act(&mut actor);
            (acted, job.map(std::thread::ScopedJoinHandle::join))
        });
        match job {
            Some(Ok((loss, seconds))) => Ok((
                acted,
                Some(Phase {
                    loss: loss?,
                    seconds,
                }),
            )),
            Some(Err(_)) => Err(DqnError::LearnerPanicked),
            None => Ok((acted, None)),
        }
    }

    /// Runs the phase still pending now, since no more steps will be taken to overlap it
    /// with (the end of training), and closes the trace's last phase.
    pub fn finish_training(&mut self) -> Result<Option<Phase>> {
        let pending = std::mem::take(&mut self.pending_gradient_steps);
        let mut phase = None;
        if pending > 0 {
            let t = Instant::now();
            let loss = self.split(false).0.train(pending)?;
            let seconds = t.elapsed().as_secs_f64();
            phase = Some(Phase { loss, seconds });
        }
        if let Some(t) = self.trace.as_mut() {
            t.phases
                .push((self.steps, self.gradient_steps, self.target_updates));
        }
        Ok(phase)
    }

    /// Copies the online network into the acting copy (made on first use), so the actor
    /// keeps the weights from before the phase that is about to run.
    fn copy_for_acting(&mut self) -> Result<()> {
        if let Some(a) = &self.acting_copy {
            a.copy_from(&self.q)?;
        } else {
            let copy = QNetwork::like(&self.q, &self.device)?;
            copy.copy_from(&self.q)?;
            self.acting_copy = Some(copy);
        }
        Ok(())
    }
}
