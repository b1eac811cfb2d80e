//! The loop's clock: absolute deadlines on CLOCK_MONOTONIC, overruns and skipped deadlines.

pub use hubo_ipc::monotonic_ns;

/// Sleeps until CLOCK_MONOTONIC reaches `deadline_ns` (absolute, so delays do not accumulate).
pub fn sleep_until(deadline_ns: u64) {
    let ts = libc::timespec {
        tv_sec: (deadline_ns / 1_000_000_000) as libc::time_t,
        tv_nsec: (deadline_ns % 1_000_000_000) as libc::c_long,
    };
    loop {
        // SAFETY: valid timespec; null remainder is allowed with TIMER_ABSTIME.
        let rc = unsafe {
            libc::clock_nanosleep(
                libc::CLOCK_MONOTONIC,
                libc::TIMER_ABSTIME,
                &ts,
                std::ptr::null_mut(),
            )
        };
        if rc != libc::EINTR {
            return;
        }
    }
}

/// The deadline schedule: next = previous + period; a cycle that ends after the next deadline is
/// an overrun, and the deadlines it missed are skipped, never burst through.
#[derive(Debug, Clone, Copy)]
pub struct Schedule {
    period_ns: u64,
    next_ns: u64,
    /// Cycles that ended after their next deadline.
    pub overruns: u64,
    /// Deadlines skipped.
    pub missed: u64,
}

impl Schedule {
    /// First deadline one period after `now_ns`.
    pub fn new(period_ns: u64, now_ns: u64) -> Self {
        Self {
            period_ns,
            next_ns: now_ns + period_ns,
            overruns: 0,
            missed: 0,
        }
    }

    /// The deadline to sleep to.
    pub fn deadline(&self) -> u64 {
        self.next_ns
    }

    /// Called when a cycle's work ends at `now_ns`: advances to the next deadline that is still
    /// ahead. Returns the number of deadlines skipped (0 if on time).
    pub fn advance(&mut self, now_ns: u64) -> u64 {
        self.next_ns += self.period_ns;
        if now_ns <= self.next_ns {
            return 0;
        }
        let skipped = (now_ns - self.next_ns) / self.period_ns + 1;
        self.next_ns += skipped * self.period_ns;
        self.overruns += 1;
        self.missed += skipped;
        skipped
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn on_time_cycles_keep_the_grid() {
        let mut s = Schedule::new(10, 0);
        assert_eq!(s.deadline(), 10);
        assert_eq!(s.advance(13), 0);
        assert_eq!(s.deadline(), 20);
        assert_eq!(s.overruns, 0);
    }

    #[test]
    fn late_cycles_skip_missed_deadlines() {
        let mut s = Schedule::new(10, 0);
        // Woke at 10, worked until 35: deadlines 20 and 30 are gone; next is 40.
        assert_eq!(s.advance(35), 2);
        assert_eq!(s.deadline(), 40);
        assert_eq!((s.overruns, s.missed), (1, 2));
        assert_eq!(s.advance(41), 0);
        assert_eq!(s.deadline(), 50);
    }
}
