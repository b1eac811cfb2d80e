//! The kinematic backend: no physics. Each joint moves toward its command at its velocity limit;
//! FT and IMU are marked unavailable, never faked. OpenHubo's "no physics" mode, for checking
//! motions quickly and for tests of everything above the backend.

use hubo_ipc::wire::{NUM_SLOTS, backend_kind};
use hubo_model::{JointLimits, JointTable};

use crate::{Backend, BackendError, Command, Measured, follow};

/// See the module docs.
pub struct KinematicBackend {
    limits: [Option<JointLimits>; NUM_SLOTS],
    max_velocity: [f64; NUM_SLOTS],
    position: [f64; NUM_SLOTS],
    target: [f64; NUM_SLOTS],
    started: bool,
}

impl KinematicBackend {
    /// A robot with the joints of `table`, every joint at 0 rad (clamped into its limits).
    pub fn new(table: &JointTable) -> Self {
        let mut max_velocity = [0.0; NUM_SLOTS];
        let mut position = [0.0; NUM_SLOTS];
        for (slot, lim) in table.slots().iter().enumerate() {
            if let Some(l) = lim {
                max_velocity[slot] = l.velocity;
                position[slot] = l.clamp(0.0);
            }
        }
        Self {
            limits: *table.slots(),
            max_velocity,
            position,
            target: position,
            started: false,
        }
    }

    /// Starts from the given positions instead of 0 (e.g. to test start-up from a bent pose).
    pub fn with_positions(mut self, position: [f64; NUM_SLOTS]) -> Self {
        self.position = position;
        self.target = position;
        self
    }

    fn fill(&self, out: &mut Measured) {
        out.position = self.position;
        out.fault = [false; NUM_SLOTS];
        for s in out.ft.iter_mut() {
            *s = Default::default(); // available = 0
        }
        for s in out.imu.iter_mut() {
            *s = Default::default();
        }
    }
}

impl Backend for KinematicBackend {
    fn kind(&self) -> u32 {
        backend_kind::KINEMATIC
    }

    fn start(&mut self, out: &mut Measured) -> Result<(), BackendError> {
        self.started = true;
        self.fill(out);
        out.velocity = [0.0; NUM_SLOTS];
        Ok(())
    }

    fn read(&mut self, dt: f64, out: &mut Measured) -> Result<(), BackendError> {
        if !self.started {
            return Err(BackendError::NotStarted);
        }
        for slot in 0..NUM_SLOTS {
            out.velocity[slot] = follow(
                &mut self.position[slot],
                self.target[slot],
                self.max_velocity[slot],
                dt,
            );
        }
        self.fill(out);
        Ok(())
    }

    fn write(&mut self, cmd: &Command) -> Result<(), BackendError> {
        if !self.started {
            return Err(BackendError::NotStarted);
        }
        cmd.store_into(&self.limits, &mut self.target)
    }

    fn stop(&mut self) -> Result<(), BackendError> {
        self.started = false;
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use hubo_ipc::slot_of;

    #[test]
    fn joints_follow_at_velocity_limit_and_sensors_are_unavailable() {
        let table = JointTable::drchubo();
        let reb = slot_of("REB").unwrap();
        let vmax = table.limits(reb).unwrap().velocity;
        let mut b = KinematicBackend::new(&table);
        let mut m = Measured::default();
        b.start(&mut m).unwrap();
        let mut cmd = Command::default();
        cmd.active[reb] = true;
        cmd.position[reb] = -1.0;
        b.write(&cmd).unwrap();
        b.read(0.01, &mut m).unwrap();
        assert!((m.position[reb] + vmax * 0.01).abs() < 1e-12);
        assert!((m.velocity[reb] + vmax).abs() < 1e-9);
        for _ in 0..200 {
            b.read(0.01, &mut m).unwrap();
        }
        assert_eq!(m.position[reb], -1.0);
        assert_eq!(m.velocity[reb], 0.0);
        assert!(m.ft.iter().all(|f| f.available == 0));
        assert!(m.imu.iter().all(|i| i.available == 0));
    }

    #[test]
    fn refuses_non_finite_commands_and_changes_nothing() {
        let table = JointTable::drchubo();
        let mut b = KinematicBackend::new(&table);
        let mut m = Measured::default();
        b.start(&mut m).unwrap();
        let mut cmd = Command::for_table(&table, &m.position);
        cmd.position[3] = 0.2;
        cmd.position[5] = f64::NAN;
        assert_eq!(
            b.write(&cmd),
            Err(BackendError::InvalidCommand {
                slot: 5,
                why: crate::CommandFault::NotFinite
            })
        );
        b.read(0.01, &mut m).unwrap();
        assert_eq!(m.position[3], 0.0);
    }

    #[test]
    fn not_started_is_an_error() {
        let mut b = KinematicBackend::new(&JointTable::drchubo());
        assert_eq!(
            b.read(0.01, &mut Measured::default()),
            Err(BackendError::NotStarted)
        );
    }
}
