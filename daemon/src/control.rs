//! The control core, pure logic: merging references from several sources, the safety layer and
//! Hubo-ACH's reference filter. No I/O, no allocation; the loop calls it once per cycle.
//!
//! Order of things in one cycle: [`Controller::accept`] for every waiting reference frame, then
//! [`Controller::update`], which holds the joints of silent streams, filters, slew-limits and
//! clamps, and leaves the command to send in [`Controller::command`].
//!
//! What it guarantees (and the tests check): every command of an active joint is finite, inside
//! the joint's limits, and differs from the previous one by at most `velocity limit × dt`.

use hubo_ipc::wire::{
    Header, NUM_REJECTION_COUNTERS, NUM_SLOTS, RefFrame, RefKind, RefMode, Rejection, joint_flags,
};
use hubo_model::{JointLimits, JointTable};

/// Most reference sources tracked at once (as many as the ref channel admits publishers).
pub const MAX_SOURCES: usize = hubo_ipc::channels::MAX_REF_PUBLISHERS;

const VALID_SLOTS: u64 = (1u64 << NUM_SLOTS) - 1;

#[derive(Debug, Clone, Copy)]
struct Source<S> {
    id: S,
    last_seen_ns: u64,
    stale: bool,
}

/// Settings of the control core.
#[derive(Debug, Clone, Copy)]
pub struct ControlSettings {
    /// Reference filter time constant, s (Hubo-ACH: ≈ 0.2 s).
    pub filter_tau_s: f64,
    /// A stream silent for longer than this is stale, ns.
    pub ref_timeout_ns: u64,
}

/// See the module docs. `S` identifies a reference source (the iceoryx2 publisher id in hubod).
pub struct Controller<S> {
    limits: [Option<JointLimits>; NUM_SLOTS],
    settings: ControlSettings,
    goal: [f64; NUM_SLOTS],
    mode: [RefMode; NUM_SLOTS],
    command: [f64; NUM_SLOTS],
    /// Persistent flags (CLAMPED, STALE_HOLD, ESTOP_HOLD, DIRECT); SLEW_LIMITED is per cycle.
    flags: [u32; NUM_SLOTS],
    /// Index into `sources` of the stream that drives the joint, if a stream does.
    owner: [Option<u8>; NUM_SLOTS],
    sources: [Option<Source<S>>; MAX_SOURCES],
    estop: bool,
    rejections: [u64; NUM_REJECTION_COUNTERS],
}

impl<S: Copy + Eq> Controller<S> {
    /// A controller for the joints of `table`, starting at the measured `position`: goal =
    /// command = position (clamped into the limits), as the hardware's start-up order requires.
    pub fn new(table: &JointTable, settings: ControlSettings, position: &[f64; NUM_SLOTS]) -> Self {
        let limits = *table.slots();
        let mut c = Self {
            limits,
            settings,
            goal: [0.0; NUM_SLOTS],
            mode: [RefMode::Filter; NUM_SLOTS],
            command: [0.0; NUM_SLOTS],
            flags: [0; NUM_SLOTS],
            owner: [None; NUM_SLOTS],
            sources: [None; MAX_SOURCES],
            estop: false,
            rejections: [0; NUM_REJECTION_COUNTERS],
        };
        for slot in 0..NUM_SLOTS {
            if let Some(l) = &limits[slot] {
                let p = if position[slot].is_finite() {
                    l.clamp(position[slot])
                } else {
                    l.clamp(0.0)
                };
                c.goal[slot] = p;
                c.command[slot] = p;
                c.flags[slot] = joint_flags::ACTIVE;
            }
        }
        c
    }

    fn reject(&mut self, why: Rejection, n: u64) {
        self.rejections[why as usize] += n;
    }

    /// Takes one reference frame from source `id`, received at `now_ns`. The frame is applied
    /// whole or not at all: a frame with any NaN, infinity, unknown mode or joint the robot does
    /// not have changes nothing (and each bad slot is counted). Values outside the position limits
    /// are clamped (and counted). Returns whether the frame was applied.
    pub fn accept(&mut self, id: S, now_ns: u64, frame: &RefFrame) -> bool {
        if Header::check(&frame.header).is_err() {
            self.reject(Rejection::WrongVersion, 1);
            return false;
        }
        if frame.mask & !VALID_SLOTS != 0 {
            self.reject(Rejection::BadSlot, 1);
            return false;
        }
        let kind = match frame.kind {
            k if k == RefKind::Setpoint as u32 => RefKind::Setpoint,
            k if k == RefKind::Stream as u32 => RefKind::Stream,
            _ => {
                self.reject(Rejection::BadKind, 1);
                return false;
            }
        };
        if self.estop {
            self.reject(Rejection::EStopActive, 1);
            return false;
        }
        // Validate every slot before touching anything.
        let mut bad = false;
        for slot in Slots(frame.mask) {
            let v = frame.value[slot];
            let why = if self.limits[slot].is_none() {
                Some(Rejection::InactiveJoint)
            } else if RefMode::from_wire(frame.mode[slot]).is_none() {
                Some(Rejection::BadMode)
            } else if v.is_nan() {
                Some(Rejection::NotANumber)
            } else if v.is_infinite() {
                Some(Rejection::Infinite)
            } else {
                None
            };
            if let Some(why) = why {
                self.reject(why, 1);
                bad = true;
            }
        }
        if bad {
            return false;
        }
        let owner = match kind {
            RefKind::Setpoint => None,
            RefKind::Stream => match self.source_index(id, now_ns) {
                Some(i) => Some(i as u8),
                None => {
                    self.reject(Rejection::TooManySources, 1);
                    return false;
                }
            },
        };
        for slot in Slots(frame.mask) {
            let lim = self.limits[slot].expect("validated above");
            let v = frame.value[slot];
            let mode = RefMode::from_wire(frame.mode[slot]).expect("validated above");
            let f = &mut self.flags[slot];
            *f &= !(joint_flags::CLAMPED | joint_flags::STALE_HOLD | joint_flags::DIRECT);
            if !lim.contains(v) {
                *f |= joint_flags::CLAMPED;
                self.rejections[Rejection::OutsideLimits as usize] += 1;
            }
            if mode == RefMode::Direct {
                *f |= joint_flags::DIRECT;
            }
            self.goal[slot] = lim.clamp(v);
            self.mode[slot] = mode;
            self.owner[slot] = owner;
        }
        true
    }

    /// The source table slot of `id`, marking it seen; a new source takes a free slot or the
    /// slot of the longest-silent stale source.
    fn source_index(&mut self, id: S, now_ns: u64) -> Option<usize> {
        let found = self
            .sources
            .iter()
            .position(|s| s.is_some_and(|s| s.id == id));
        let index = found
            .or_else(|| self.sources.iter().position(Option::is_none))
            .or_else(|| {
                (0..MAX_SOURCES)
                    .filter(|i| self.sources[*i].is_some_and(|s| s.stale))
                    .min_by_key(|i| self.sources[*i].map_or(0, |s| s.last_seen_ns))
            })?;
        if found.is_none() {
            // A recycled slot: forget what it owned (those joints are already held).
            for o in self.owner.iter_mut() {
                if *o == Some(index as u8) {
                    *o = None;
                }
            }
        }
        self.sources[index] = Some(Source {
            id,
            last_seen_ns: now_ns,
            stale: false,
        });
        Some(index)
    }

    /// E-stop: every joint holds the measured position (reached at no more than its velocity
    /// limit); references are refused until [`Controller::release`].
    pub fn estop(&mut self, measured: &[f64; NUM_SLOTS]) {
        self.estop = true;
        for slot in 0..NUM_SLOTS {
            if let Some(l) = &self.limits[slot] {
                let p = if measured[slot].is_finite() {
                    l.clamp(measured[slot])
                } else {
                    self.command[slot]
                };
                self.goal[slot] = p;
                self.mode[slot] = RefMode::Direct;
                self.owner[slot] = None;
                self.flags[slot] |= joint_flags::ESTOP_HOLD;
            }
        }
    }

    /// A board command moved the joint's reference (homing: to 0; control on: to where the joint
    /// is): goal and command become `position` at once (clamped), no stream drives the joint.
    /// The board itself moves the joint meanwhile, so this is no jump of the motor's reference.
    pub fn hold_at(&mut self, slot: usize, position: f64) {
        let Some(l) = self.limits.get(slot).copied().flatten() else {
            return;
        };
        if !position.is_finite() {
            return;
        }
        let p = l.clamp(position);
        self.goal[slot] = p;
        self.command[slot] = p;
        self.mode[slot] = RefMode::Direct;
        self.owner[slot] = None;
    }

    /// A trajectory's desired position for this cycle: the goal, in direct mode (the safety layer
    /// still slew-limits and clamps it). Ignored during e-stop and for non-finite values, joints
    /// the robot does not have, or values outside the limits (clamped, counted).
    pub fn drive(&mut self, slot: usize, position: f64) {
        let Some(l) = self.limits.get(slot).copied().flatten() else {
            return;
        };
        if self.estop || !position.is_finite() {
            return;
        }
        let f = &mut self.flags[slot];
        *f &= !(joint_flags::CLAMPED | joint_flags::STALE_HOLD);
        *f |= joint_flags::DIRECT;
        if !l.contains(position) {
            *f |= joint_flags::CLAMPED;
            self.rejections[Rejection::OutsideLimits as usize] += 1;
        }
        self.goal[slot] = l.clamp(position);
        self.mode[slot] = RefMode::Direct;
        self.owner[slot] = None;
    }

    /// Leaves e-stop; joints keep holding until new references arrive. Returns whether e-stop was
    /// engaged.
    pub fn release(&mut self) -> bool {
        let was = self.estop;
        self.estop = false;
        for f in self.flags.iter_mut() {
            *f &= !joint_flags::ESTOP_HOLD;
        }
        was
    }

    /// One control step of `dt` seconds: hold silent streams, filter, slew-limit, clamp.
    pub fn update(&mut self, now_ns: u64, dt: f64) {
        self.hold_silent_streams(now_ns);
        let alpha = if dt > 0.0 {
            1.0 - (-dt / self.settings.filter_tau_s).exp()
        } else {
            0.0
        };
        for slot in 0..NUM_SLOTS {
            let Some(lim) = self.limits[slot] else {
                continue;
            };
            let prev = self.command[slot];
            let wanted = match self.mode[slot] {
                RefMode::Filter => prev + alpha * (self.goal[slot] - prev),
                RefMode::Direct => self.goal[slot],
            };
            let step = lim.velocity * dt.max(0.0);
            let delta = wanted - prev;
            self.flags[slot] &= !joint_flags::SLEW_LIMITED;
            let delta = if delta.abs() > step {
                self.flags[slot] |= joint_flags::SLEW_LIMITED;
                step.copysign(delta)
            } else {
                delta
            };
            let next = lim.clamp(prev + delta);
            // Cannot happen with finite inputs; if it ever did, keep the last safe command.
            if next.is_finite() {
                self.command[slot] = next;
            }
        }
    }

    fn hold_silent_streams(&mut self, now_ns: u64) {
        for i in 0..MAX_SOURCES {
            let Some(src) = &mut self.sources[i] else {
                continue;
            };
            if src.stale || now_ns.saturating_sub(src.last_seen_ns) <= self.settings.ref_timeout_ns
            {
                continue;
            }
            src.stale = true;
            self.rejections[Rejection::StaleSource as usize] += 1;
            for slot in 0..NUM_SLOTS {
                if self.owner[slot] == Some(i as u8) {
                    self.owner[slot] = None;
                    self.goal[slot] = self.command[slot];
                    self.flags[slot] |= joint_flags::STALE_HOLD;
                }
            }
        }
    }

    /// Commands of this cycle, per slot (0 for slots the robot does not have).
    pub fn command(&self) -> &[f64; NUM_SLOTS] {
        &self.command
    }

    /// Goals (accepted, clamped references), per slot.
    pub fn goal(&self) -> &[f64; NUM_SLOTS] {
        &self.goal
    }

    /// [`joint_flags`] per slot (without FAULT, which the backend reports).
    pub fn flags(&self) -> &[u32; NUM_SLOTS] {
        &self.flags
    }

    /// Limits per slot.
    pub fn limits(&self) -> &[Option<JointLimits>; NUM_SLOTS] {
        &self.limits
    }

    /// Rejection counters by [`Rejection`] index.
    pub fn rejections(&self) -> &[u64; NUM_REJECTION_COUNTERS] {
        &self.rejections
    }

    /// Counts a rejection found outside this core (a malformed command, say).
    pub fn count(&mut self, why: Rejection) {
        self.reject(why, 1);
    }

    /// Whether e-stop is engaged.
    pub fn estopped(&self) -> bool {
        self.estop
    }

    /// The settings.
    pub fn settings(&self) -> &ControlSettings {
        &self.settings
    }
}

/// Iterates the set bits of a slot mask.
pub(crate) struct Slots(pub(crate) u64);

impl Iterator for Slots {
    type Item = usize;
    fn next(&mut self) -> Option<usize> {
        if self.0 == 0 {
            return None;
        }
        let slot = self.0.trailing_zeros() as usize;
        self.0 &= self.0 - 1;
        Some(slot)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use hubo_ipc::slot_of;
    use hubo_ipc::wire::WIRE_VERSION;

    const DT: f64 = 0.01;
    const MS: u64 = 1_000_000;

    fn ctl() -> Controller<u32> {
        let s = ControlSettings {
            filter_tau_s: 0.2,
            ref_timeout_ns: 500 * MS,
        };
        Controller::new(&JointTable::drchubo(), s, &[0.0; NUM_SLOTS])
    }

    fn frame(kind: RefKind, pairs: &[(&str, f64)], mode: RefMode) -> RefFrame {
        let mut f = RefFrame::empty(kind);
        for (n, v) in pairs {
            f.set(slot_of(n).unwrap(), *v, mode);
        }
        f
    }

    fn run(c: &mut Controller<u32>, t0: u64, cycles: u64) -> u64 {
        let mut t = t0;
        for _ in 0..cycles {
            t += 10 * MS;
            let before = *c.command();
            c.update(t, DT);
            check_invariants(c, &before);
        }
        t
    }

    fn check_invariants(c: &Controller<u32>, before: &[f64; NUM_SLOTS]) {
        for (slot, lim) in c.limits().iter().enumerate() {
            let Some(l) = lim else { continue };
            let x = c.command()[slot];
            assert!(
                x.is_finite() && l.contains(x),
                "slot {slot}: {x} outside {l:?}"
            );
            assert!(
                (x - before[slot]).abs() <= l.velocity * DT + 1e-12,
                "slot {slot} jumped"
            );
        }
    }

    #[test]
    fn direct_mode_reaches_goal_at_velocity_limit() {
        let mut c = ctl();
        let reb = slot_of("REB").unwrap();
        assert!(c.accept(
            1,
            0,
            &frame(RefKind::Setpoint, &[("REB", -1.5)], RefMode::Direct)
        ));
        run(&mut c, 0, 1);
        assert!((c.command()[reb] + 3.0 * DT).abs() < 1e-12); // REB limit 3 rad/s
        assert!(c.flags()[reb] & joint_flags::SLEW_LIMITED != 0);
        run(&mut c, 0, 100);
        assert_eq!(c.command()[reb], -1.5);
    }

    #[test]
    fn filter_mode_is_first_order_with_its_time_constant() {
        let mut c = ctl();
        let wst = slot_of("WST").unwrap();
        c.accept(
            1,
            0,
            &frame(RefKind::Setpoint, &[("WST", 0.1)], RefMode::Filter),
        );
        run(&mut c, 0, 20); // one time constant (0.2 s)
        let x = c.command()[wst];
        assert!((x - 0.1 * (1.0 - (-1.0f64).exp())).abs() < 1e-9, "{x}");
    }

    #[test]
    fn masks_do_not_overwrite_each_other() {
        let mut c = ctl();
        c.accept(
            1,
            0,
            &frame(RefKind::Setpoint, &[("REB", -1.0)], RefMode::Direct),
        );
        c.accept(
            2,
            0,
            &frame(RefKind::Setpoint, &[("LEB", -0.5)], RefMode::Direct),
        );
        run(&mut c, 0, 100);
        assert_eq!(c.command()[slot_of("REB").unwrap()], -1.0);
        assert_eq!(c.command()[slot_of("LEB").unwrap()], -0.5);
    }

    #[test]
    fn bad_frames_change_nothing_and_are_counted() {
        let mut c = ctl();
        let reb = slot_of("REB").unwrap();
        c.accept(
            1,
            0,
            &frame(RefKind::Setpoint, &[("REB", -1.0)], RefMode::Direct),
        );
        let cases: [(RefFrame, Rejection); 6] = [
            (
                frame(RefKind::Setpoint, &[("REB", f64::NAN)], RefMode::Direct),
                Rejection::NotANumber,
            ),
            (
                frame(
                    RefKind::Setpoint,
                    &[("LEB", 0.1), ("REB", f64::INFINITY)],
                    RefMode::Direct,
                ),
                Rejection::Infinite,
            ),
            (
                frame(
                    RefKind::Setpoint,
                    &[("REB", f64::NEG_INFINITY)],
                    RefMode::Direct,
                ),
                Rejection::Infinite,
            ),
            (
                frame(RefKind::Setpoint, &[("RF3", 0.1)], RefMode::Direct),
                Rejection::InactiveJoint,
            ),
            (
                {
                    let mut f = frame(RefKind::Setpoint, &[("REB", 0.1)], RefMode::Direct);
                    f.mask |= 1 << 50;
                    f
                },
                Rejection::BadSlot,
            ),
            (
                {
                    let mut f = frame(RefKind::Setpoint, &[("REB", 0.1)], RefMode::Direct);
                    f.header.version = WIRE_VERSION + 1;
                    f
                },
                Rejection::WrongVersion,
            ),
        ];
        for (f, why) in cases {
            let before = c.rejections()[why as usize];
            assert!(!c.accept(1, 0, &f), "{why:?}");
            assert_eq!(c.rejections()[why as usize], before + 1, "{why:?}");
            assert_eq!(c.goal()[reb], -1.0, "{why:?} changed the goal");
            assert_eq!(
                c.goal()[slot_of("LEB").unwrap()],
                0.0,
                "{why:?} applied part of a frame"
            );
        }
        let mut f = frame(RefKind::Setpoint, &[("REB", 0.1)], RefMode::Direct);
        f.mode[reb] = 9;
        assert!(!c.accept(1, 0, &f));
        assert_eq!(c.rejections()[Rejection::BadMode as usize], 1);
    }

    #[test]
    fn values_beyond_limits_are_clamped_and_counted() {
        let mut c = ctl();
        let reb = slot_of("REB").unwrap();
        assert!(c.accept(
            1,
            0,
            &frame(RefKind::Setpoint, &[("REB", -1e9)], RefMode::Direct)
        ));
        assert_eq!(c.goal()[reb], -2.66);
        assert!(c.flags()[reb] & joint_flags::CLAMPED != 0);
        assert_eq!(c.rejections()[Rejection::OutsideLimits as usize], 1);
        run(&mut c, 0, 200);
        assert_eq!(c.command()[reb], -2.66);
    }

    #[test]
    fn silent_stream_is_held_setpoints_are_not() {
        let mut c = ctl();
        let reb = slot_of("REB").unwrap();
        let leb = slot_of("LEB").unwrap();
        c.accept(
            7,
            0,
            &frame(RefKind::Stream, &[("REB", -2.0)], RefMode::Direct),
        );
        c.accept(
            8,
            0,
            &frame(RefKind::Setpoint, &[("LEB", -2.0)], RefMode::Direct),
        );
        let t = run(&mut c, 0, 20); // 0.2 s: REB moved 0.6 rad toward -2.0
        let held = c.command()[reb];
        assert!(held < -0.5 && held > -2.0);
        let t = run(&mut c, t, 40); // silent for 0.6 s > 0.5 s timeout
        assert!(c.flags()[reb] & joint_flags::STALE_HOLD != 0);
        assert_eq!(c.rejections()[Rejection::StaleSource as usize], 1);
        let at_stale = c.command()[reb];
        run(&mut c, t, 100);
        assert_eq!(
            c.command()[reb],
            at_stale,
            "a stale stream's joint must hold"
        );
        assert_eq!(c.command()[leb], -2.0, "a set-point is held, not dropped");
        // The stream comes back: it drives again.
        c.accept(
            7,
            t + 2_000 * MS,
            &frame(RefKind::Stream, &[("REB", -2.0)], RefMode::Direct),
        );
        assert_eq!(c.flags()[reb] & joint_flags::STALE_HOLD, 0);
    }

    #[test]
    fn estop_holds_measured_position_until_release() {
        let mut c = ctl();
        let reb = slot_of("REB").unwrap();
        c.accept(
            1,
            0,
            &frame(RefKind::Setpoint, &[("REB", -2.0)], RefMode::Direct),
        );
        let t = run(&mut c, 0, 10);
        let mut measured = *c.command();
        measured[reb] = -0.25;
        c.estop(&measured);
        assert!(!c.accept(
            1,
            t,
            &frame(RefKind::Setpoint, &[("REB", 0.3)], RefMode::Direct)
        ));
        assert_eq!(c.rejections()[Rejection::EStopActive as usize], 1);
        let t = run(&mut c, t, 100);
        assert_eq!(c.command()[reb], -0.25);
        assert!(c.release());
        run(&mut c, t, 10);
        assert_eq!(
            c.command()[reb],
            -0.25,
            "release must not jump back to the old goal"
        );
        assert!(c.accept(
            1,
            t,
            &frame(RefKind::Setpoint, &[("REB", 0.3)], RefMode::Direct)
        ));
    }

    #[test]
    fn start_takes_measured_position_clamped() {
        let mut pos = [0.0; NUM_SLOTS];
        pos[slot_of("REB").unwrap()] = -0.7;
        pos[slot_of("RKN").unwrap()] = -0.3; // below the knee's lower limit 0
        let s = ControlSettings {
            filter_tau_s: 0.2,
            ref_timeout_ns: 500 * MS,
        };
        let c: Controller<u32> = Controller::new(&JointTable::drchubo(), s, &pos);
        assert_eq!(c.command()[slot_of("REB").unwrap()], -0.7);
        assert_eq!(c.command()[slot_of("RKN").unwrap()], 0.0);
    }

    #[test]
    fn sources_beyond_capacity_are_refused_until_one_goes_stale() {
        let mut c = ctl();
        for id in 0..MAX_SOURCES as u32 {
            assert!(c.accept(
                id,
                0,
                &frame(RefKind::Stream, &[("WST", 0.0)], RefMode::Filter)
            ));
        }
        assert!(!c.accept(
            99,
            0,
            &frame(RefKind::Stream, &[("WST", 0.0)], RefMode::Filter)
        ));
        assert_eq!(c.rejections()[Rejection::TooManySources as usize], 1);
        c.update(600 * MS, DT); // every source is now stale
        assert!(c.accept(
            99,
            600 * MS,
            &frame(RefKind::Stream, &[("WST", 0.0)], RefMode::Filter)
        ));
    }
}
