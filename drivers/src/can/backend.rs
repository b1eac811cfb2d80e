//! The `can` backend: the thin I/O shell around the pure CAN cycle ([`super::cycle`]). Each
//! cycle `write` sends the reference frames the cycle queued; `read` sends its requests, all at
//! once, then passes replies to it until each has come or the reply timeout has passed (bounded,
//! sleeping in the kernel); a bus that fails is closed and reopened when the cycle says so. What
//! is concluded from the replies (positions, faults, counters) is the cycle's. No allocation
//! after `start`.

use std::collections::BTreeMap;
use std::time::{Duration, Instant};

use hubo_ipc::wire::{BusState, backend_kind};
use hubo_model::{JointTable, SettingError};

use super::bus::{CanBus, Received, wait_readable};
use super::cycle::Cycle;
use super::params::ParamFrame;
use super::table::CanTable;
use crate::{Backend, BackendError, BoardCommand, Command, HoldAt, Measured, Refusal};

/// Settings of the `can` backend (the `[can]` table of hubod's config).
#[derive(Debug, Clone, PartialEq, serde::Deserialize, serde::Serialize)]
#[serde(deny_unknown_fields, default)]
pub struct CanSettings {
    /// Interfaces of bus 0 (legs, waist, foot sensors, IMU) and bus 1 (arms, neck, hands).
    pub buses: [String; 2],
    /// How long `read` waits for all replies, s [0.002]. Hubo-ACH waited 180 µs per reply.
    pub reply_timeout_s: f64,
    /// A board that misses this many cycles in a row is faulted [3].
    pub fault_after_cycles: u32,
    /// Cycles between attempts to reopen a failed bus [100].
    pub reopen_every_cycles: u32,
    /// DRC fingers take a current, not a position: hubod still commands their positions, and the
    /// driver sends `gain · (reference − position)`, A/rad [1.0] (saturated at the board's 0.1 A).
    pub drc_finger_gain_a_per_rad: f64,
    /// Hubo+ fingers take an open-loop duty: the driver sends `gain · (reference − position)`,
    /// duty/rad [1.0] (1 = 100 %; saturated at ±100 %, as Hubo-ACH clamps it).
    pub huboplus_finger_gain_duty_per_rad: f64,
    /// Position-loop gains to set on the boards at start, by joint (`[can.gains.RKN]`); the
    /// boards keep their own for the others.
    pub gains: BTreeMap<String, GainSet>,
    /// Current-loop gains to set at start, by joint (`[can.current_gains.RKN]`).
    pub current_gains: BTreeMap<String, GainSet>,
    /// Read every joint's board parameters (frames A–I) at start, as Hubo-ACH did [true].
    pub read_board_params: bool,
    /// How long to wait for each parameter frame, s [0.02]: at most 9 frames × this per joint.
    pub board_param_timeout_s: f64,
}

/// A board's gains: its own integers (0-65535), as `H_SET_POS_GAIN` / `H_SET_CUR_GAIN` take them.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Deserialize, serde::Serialize)]
#[serde(deny_unknown_fields)]
pub struct GainSet {
    /// Proportional.
    pub kp: u16,
    /// Integral.
    pub ki: u16,
    /// Derivative.
    pub kd: u16,
}

impl Default for CanSettings {
    fn default() -> Self {
        Self {
            buses: ["can0".into(), "can1".into()],
            reply_timeout_s: 0.002,
            fault_after_cycles: 3,
            reopen_every_cycles: 100,
            drc_finger_gain_a_per_rad: 1.0,
            huboplus_finger_gain_duty_per_rad: 1.0,
            gains: BTreeMap::new(),
            current_gains: BTreeMap::new(),
            read_board_params: true,
            board_param_timeout_s: 0.02,
        }
    }
}

impl CanSettings {
    /// Checks every value; the error names the key, the value and the limit.
    pub fn validate(&self) -> Result<(), SettingError> {
        let bad = |key, value: String, limit| Err(SettingError { key, value, limit });
        if !(self.reply_timeout_s.is_finite() && (0.0001..=0.5).contains(&self.reply_timeout_s)) {
            return bad(
                "can.reply_timeout_s",
                self.reply_timeout_s.to_string(),
                "must be between 0.0001 and 0.5 s",
            );
        }
        if !(1..=1000).contains(&self.fault_after_cycles) {
            return bad(
                "can.fault_after_cycles",
                self.fault_after_cycles.to_string(),
                "must be 1-1000",
            );
        }
        if !(1..=100_000).contains(&self.reopen_every_cycles) {
            return bad(
                "can.reopen_every_cycles",
                self.reopen_every_cycles.to_string(),
                "must be 1-100000",
            );
        }
        if !(self.drc_finger_gain_a_per_rad.is_finite()
            && (0.0..=100.0).contains(&self.drc_finger_gain_a_per_rad))
        {
            return bad(
                "can.drc_finger_gain_a_per_rad",
                self.drc_finger_gain_a_per_rad.to_string(),
                "must be between 0 and 100 A/rad",
            );
        }
        if !(self.huboplus_finger_gain_duty_per_rad.is_finite()
            && (0.0..=10.0).contains(&self.huboplus_finger_gain_duty_per_rad))
        {
            return bad(
                "can.huboplus_finger_gain_duty_per_rad",
                self.huboplus_finger_gain_duty_per_rad.to_string(),
                "must be between 0 and 10 per rad",
            );
        }
        if !(self.board_param_timeout_s.is_finite()
            && (0.001..=0.5).contains(&self.board_param_timeout_s))
        {
            return bad(
                "can.board_param_timeout_s",
                self.board_param_timeout_s.to_string(),
                "must be between 0.001 and 0.5 s",
            );
        }
        for (key, table) in [
            ("can.gains", &self.gains),
            ("can.current_gains", &self.current_gains),
        ] {
            if let Some(name) = table.keys().find(|n| hubo_ipc::joint_slot(n).is_err()) {
                return bad(key, format!("'{name}'"), "must be Hubo-ACH joint names");
            }
        }
        if let Some(b) = self.buses.iter().find(|b| b.is_empty() || b.len() > 15) {
            return bad(
                "can.buses",
                format!("'{b}'"),
                "must be interface names of 1-15 characters",
            );
        }
        Ok(())
    }
}

/// See the module docs.
pub struct CanBackend {
    cycle: Cycle,
    settings: CanSettings,
    buses: [Option<CanBus>; 2],
    started: bool,
    warnings: Vec<String>,
}

impl CanBackend {
    /// A backend for the boards of `table` on the buses of `settings` (opened by `start`),
    /// accepting commands inside the limits of `joints`.
    pub fn new(joints: &JointTable, table: CanTable, settings: CanSettings) -> Self {
        Self {
            cycle: Cycle::new(joints, table, &settings),
            settings,
            buses: [None, None],
            started: false,
            warnings: Vec::new(),
        }
    }

    /// The bus counters so far.
    pub fn counters(&self) -> BusState {
        self.cycle.counters()
    }

    /// Sends what the cycle queued; a bus that fails is closed (the cycle counts it).
    fn flush(&mut self) {
        for i in 0..self.cycle.outbox().frames().len() {
            let (bus, frame) = self.cycle.outbox().frames()[i];
            let b = usize::from(bus);
            let Some(handle) = &self.buses[b] else {
                continue;
            };
            if handle.send(&frame).is_ok() {
                self.cycle.sent();
            } else {
                self.buses[b] = None;
                self.cycle.bus_failed(b);
            }
        }
        self.cycle.clear_outbox();
    }

    /// Every joint's parameter frames, one request and one reply at a time as Hubo-ACH read
    /// them (a board answers them on the ID of its current replies, so nothing else may be
    /// asked meanwhile); each waits at most `board_param_timeout_s`. A request not answered in
    /// time is asked once more (a reply late on a loaded bus is not a missing board); a joint
    /// whose first frame is not answered either time is asked nothing further, so an absent
    /// board costs two timeouts per joint, not two per frame. Start only.
    fn read_board_params(&mut self) {
        let timeout = Duration::from_secs_f64(self.settings.board_param_timeout_s);
        // The joint being read, and whether to keep asking it.
        let mut current: Option<(usize, bool)> = None;
        for (slot, bus, frame, request, reply_id) in self.cycle.param_requests() {
            match current {
                Some((s, false)) if s == slot => continue,
                Some((s, _)) if s == slot => {}
                _ => current = Some((slot, true)),
            }
            let Some(handle) = &self.buses[usize::from(bus)] else {
                continue;
            };
            let Ok(f) = request.encode() else { continue };
            let mut answered = false;
            for _try in 0..2 {
                // What is still queued is a late answer to something else.
                while let Ok(Some(_)) = handle.try_recv() {}
                if handle.send(&f).is_err() {
                    break;
                }
                let deadline = Instant::now() + timeout;
                'wait: while let Some(left) = deadline.checked_duration_since(Instant::now()) {
                    let mut buses = [None, None];
                    buses[usize::from(bus)] = Some(handle);
                    if wait_readable(buses, left).is_err() {
                        break;
                    }
                    while let Ok(Some(r)) = handle.try_recv() {
                        if let Received::Frame(f) = r
                            && f.id == reply_id
                            && f.len == 8
                        {
                            self.cycle.param_reply(slot, frame, &f.data);
                            answered = true;
                            break 'wait;
                        }
                    }
                }
                if answered {
                    break;
                }
            }
            if !answered && current == Some((slot, true)) && frame == ParamFrame::ALL[0] {
                // Its first frame, twice unanswered: no board there.
                current = Some((slot, false));
            }
        }
    }

    /// Tries the buses the cycle says are due. Not real-time, but only while a bus is down
    /// (its joints are faulted then).
    fn reopen(&mut self) {
        for (b, due) in self.cycle.reopen_due().into_iter().enumerate() {
            if due && let Ok(bus) = CanBus::open(&self.settings.buses[b]) {
                self.buses[b] = Some(bus);
                self.cycle.bus_opened(b);
            }
        }
    }

    /// One read cycle's I/O: the requests out, then replies in until all came or `timeout`.
    fn exchange(&mut self, timeout: Duration) {
        self.cycle.begin_read();
        self.flush();
        let deadline = Instant::now() + timeout;
        while self.cycle.expecting() > 0 && self.buses.iter().any(Option::is_some) {
            let now = Instant::now();
            if now >= deadline {
                break;
            }
            // On an error, let the reads find out which bus failed.
            let ready = wait_readable(
                [self.buses[0].as_ref(), self.buses[1].as_ref()],
                deadline - now,
            )
            .unwrap_or([true; 2]);
            for (b, _) in ready.iter().enumerate().filter(|(_, r)| **r) {
                // Drain what is queued: replies of both buses arrive together.
                while let Some(bus) = &self.buses[b] {
                    match bus.try_recv() {
                        Ok(Some(r)) => self.cycle.received(r),
                        Ok(None) => break,
                        Err(_) => {
                            self.buses[b] = None;
                            self.cycle.bus_failed(b);
                        }
                    }
                }
            }
        }
    }
}

impl Backend for CanBackend {
    fn kind(&self) -> u32 {
        backend_kind::CAN
    }

    fn start_warnings(&self) -> Vec<String> {
        self.warnings.clone()
    }

    fn board_params_generation(&self) -> u64 {
        self.cycle.params_generation()
    }

    fn board_params(&self, out: &mut hubo_ipc::wire::BoardParamsFrame) {
        self.cycle.fill_board_params(out);
    }

    fn start(&mut self, out: &mut Measured) -> Result<(), BackendError> {
        for b in 0..2 {
            let bus = CanBus::open(&self.settings.buses[b]).map_err(|error| BackendError::Bus {
                bus: b as u8,
                error,
            })?;
            self.buses[b] = Some(bus);
            self.cycle.bus_opened(b);
        }
        self.started = true;
        // The hardware's start-up order: read every encoder (patiently), take ref = position.
        let patient = Duration::from_secs_f64(self.settings.reply_timeout_s.max(0.05));
        for _ in 0..3 {
            self.exchange(patient);
            if self.cycle.all_answered() {
                break;
            }
        }
        // The rest of the boards' status, one request each, so that ctrl's rule (homed joints
        // only) holds from the first cycle.
        for _ in 0..self.cycle.board_count() {
            self.exchange(patient);
        }
        if self.settings.read_board_params {
            self.read_board_params();
            self.warnings = self.cycle.param_warnings();
        }
        self.cycle.params_read(self.settings.read_board_params);
        self.cycle.end_start(out);
        // The configured gains; a joint whose board cannot take them stops the start.
        for (current, table) in [
            (false, &self.settings.gains),
            (true, &self.settings.current_gains),
        ] {
            for (name, g) in table {
                let slot = hubo_ipc::joint_slot(name).expect("checked by validate");
                let cmd = BoardCommand::Gains {
                    slot,
                    current,
                    kp: g.kp,
                    ki: g.ki,
                    kd: g.kd,
                };
                self.cycle
                    .board_command(cmd)
                    .map_err(|r| BackendError::Gains {
                        slot: slot as u8,
                        current,
                        reason: r.reason,
                    })?;
            }
        }
        self.flush();
        Ok(())
    }

    fn read(&mut self, dt: f64, out: &mut Measured) -> Result<(), BackendError> {
        if !self.started {
            return Err(BackendError::NotStarted);
        }
        self.reopen();
        self.exchange(Duration::from_secs_f64(self.settings.reply_timeout_s));
        self.cycle.end_read(dt, out);
        Ok(())
    }

    fn write(&mut self, cmd: &Command) -> Result<(), BackendError> {
        if !self.started {
            return Err(BackendError::NotStarted);
        }
        self.cycle.command(cmd)?;
        self.flush();
        Ok(())
    }

    fn stop(&mut self) -> Result<(), BackendError> {
        self.started = false;
        for b in 0..2 {
            if self.buses[b].take().is_some() {
                self.cycle.bus_closed(b);
            }
        }
        Ok(())
    }

    fn board_command(&mut self, cmd: BoardCommand) -> Result<HoldAt, Refusal> {
        if !self.started {
            return Err(Refusal {
                reason: "the CAN backend is not started",
                slot: None,
            });
        }
        let hold = self.cycle.board_command(cmd)?;
        self.flush();
        Ok(hold)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_bus_that_cannot_be_opened_is_named_with_the_os_reason() {
        let settings = CanSettings {
            buses: ["nosuchcan0".into(), "nosuchcan1".into()],
            ..CanSettings::default()
        };
        let mut b = CanBackend::new(&JointTable::drchubo(), CanTable::drchubo(), settings);
        let e = b.start(&mut Measured::default()).unwrap_err();
        let BackendError::Bus { bus: 0, error } = e else {
            panic!("{e:?}");
        };
        let super::super::bus::BusError::Open { name, errno } = error else {
            panic!("{error:?}");
        };
        assert_eq!(name.as_str(), "nosuchcan0");
        // No such device where the kernel has CAN, no such address family where it has none.
        assert!(
            errno.0 == libc::ENODEV || errno.0 == libc::EAFNOSUPPORT,
            "{errno:?}"
        );
        let text = e.to_string();
        assert!(
            text.starts_with("CAN bus 0: CAN interface nosuchcan0: ") && text.contains("os error"),
            "{text}"
        );
        // The error is Copy: made on the failure path without allocating.
        let copy = e;
        assert_eq!(copy, e);
        assert_eq!(
            b.read(0.01, &mut Measured::default()),
            Err(BackendError::NotStarted)
        );
    }
}
