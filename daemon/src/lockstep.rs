//! Lock-step with external clients: in `clock = "lockstep"`, each cycle begins only when every
//! joined client answered the last state (a reference frame carrying its token and that state's
//! `seq`), so a controller in another process sees every state and its reference lands in the
//! next cycle, as in real time, and a simulated run of it is deterministic. A client that does
//! not answer within `lockstep.answer_timeout_s` is dropped and named in the log, never waited
//! for again; the loop then sleeps to real-time deadlines (its silent streams hold) until a
//! client joins. The channel process takes joins and answers into the link's slots
//! (`host.rs`); this waits on them, between cycles, never inside one.

use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Duration;

use hubo_ipc::monotonic_ns;
use hubo_ipc::wire::MAX_LOCKSTEP_CLIENTS;

use crate::config::LockstepConfig;
use crate::link::{Shared, futex_wait};
use crate::logq::{LogQueue, LogRecord};

/// What the slots say about the state `last_seq` (pure: the decision apart from the waiting).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Tally {
    /// Clients joined.
    pub joined: u32,
    /// Bit per slot: joined and not yet answered `last_seq`.
    pub missing: u8,
}

/// Counts the joined clients of `slots` (token, answered) and which of them still owe `last_seq`.
pub fn tally(slots: &[(u64, u64); MAX_LOCKSTEP_CLIENTS], last_seq: u64) -> Tally {
    let mut t = Tally {
        joined: 0,
        missing: 0,
    };
    for (i, (token, answered)) in slots.iter().enumerate() {
        if *token != 0 {
            t.joined += 1;
            if *answered < last_seq {
                t.missing |= 1 << i;
            }
        }
    }
    t
}

/// The loop's side of lock-step.
pub struct Lockstep {
    settings: LockstepConfig,
    /// The first cycle began (after `settings.clients` joined, or the join timeout).
    begun: bool,
    /// Fallen back to real time.
    held: bool,
    /// Clients dropped for not answering, since start.
    pub timeouts: u64,
    /// How long the last wait took, ns.
    pub wait_ns: u64,
}

impl Lockstep {
    /// With `settings`.
    pub fn new(settings: LockstepConfig) -> Self {
        Self {
            settings,
            begun: false,
            held: false,
            timeouts: 0,
            wait_ns: 0,
        }
    }

    /// Whether the loop runs in real time for now (a client timed out, or none joined).
    pub fn held(&self) -> bool {
        self.held
    }

    /// Before the cycle after state `last_seq`: waits until every joined client answered it (and,
    /// before the first cycle, until `lockstep.clients` joined). Returns at once when held and
    /// nobody joined; returns early when `stop` is set. Allocation-free.
    pub fn wait(&mut self, sh: &Shared, last_seq: u64, stop: &AtomicBool, log: &LogQueue) {
        let start = monotonic_ns();
        loop {
            let bell = sh.lockstep_bell.load(Ordering::Acquire);
            let mut slots = [(0u64, 0u64); MAX_LOCKSTEP_CLIENTS];
            for (out, s) in slots.iter_mut().zip(&sh.lockstep) {
                *out = (
                    s.token.load(Ordering::Acquire),
                    s.answered.load(Ordering::Acquire),
                );
            }
            let t = tally(&slots, last_seq);
            if self.held {
                if t.joined == 0 {
                    self.wait_ns = 0;
                    return;
                }
                self.held = false;
                log.push(LogRecord::LockstepResumed);
            }
            let needed = if self.begun { 0 } else { self.settings.clients };
            if t.joined >= needed && t.missing == 0 {
                self.begun = true;
                self.wait_ns = monotonic_ns() - start;
                return;
            }
            let waited = monotonic_ns() - start;
            let joining = t.joined < needed;
            let timeout_s = if joining {
                self.settings.join_timeout_s
            } else {
                self.settings.answer_timeout_s
            };
            let timeout_ns = (timeout_s * 1e9) as u64;
            if waited >= timeout_ns {
                if joining {
                    log.push(LogRecord::LockstepNoClients {
                        needed,
                        joined: t.joined,
                    });
                }
                for (i, s) in sh.lockstep.iter().enumerate() {
                    if t.missing & (1 << i) != 0 {
                        log.push(LogRecord::LockstepTimeout {
                            token: slots[i].0,
                            seq: last_seq,
                            waited_ms: waited / 1_000_000,
                        });
                        // Only if it is still that client (it may have left and another joined).
                        let _ = s.token.compare_exchange(
                            slots[i].0,
                            0,
                            Ordering::AcqRel,
                            Ordering::Acquire,
                        );
                        self.timeouts += 1;
                    }
                }
                self.begun = true;
                self.held = true;
                self.wait_ns = waited;
                return;
            }
            if stop.load(Ordering::Relaxed) {
                return;
            }
            // Woken by the channel process's bell; the slice bounds how late a stop is seen.
            let left = Duration::from_nanos(timeout_ns - waited).min(Duration::from_millis(20));
            futex_wait(&sh.lockstep_bell, bell, left);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_tally_names_the_joined_clients_that_still_owe_the_last_state() {
        let mut slots = [(0u64, 0u64); MAX_LOCKSTEP_CLIENTS];
        assert_eq!(
            tally(&slots, 7),
            Tally {
                joined: 0,
                missing: 0
            }
        );
        slots[0] = (11, 7);
        slots[3] = (12, 6);
        slots[5] = (13, 0);
        let t = tally(&slots, 7);
        assert_eq!(t.joined, 3);
        assert_eq!(t.missing, (1 << 3) | (1 << 5));
        slots[3].1 = 9; // answered a later state: it owes nothing
        assert_eq!(tally(&slots, 7).missing, 1 << 5);
    }
}
