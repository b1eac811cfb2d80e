//! `hubo._hubo`: the Rust half of the Python package `hubo` (python/hubo/ is the Python half).
//! It talks to hubod over the same iceoryx2 shared memory as the `hubo` CLI, through the same
//! crates: the state as typed objects and numpy arrays, poses and streams checked before they
//! are sent, commands and trajectories with hubod's own refusals raised as exceptions.

use std::cell::RefCell;
use std::rc::Rc;
use std::time::{Duration, Instant};

use hubo_ipc::wire::{
    ALL_JOINTS, CommandCode, CommandRequest, CommandStatus, FT_NAMES, IMU_NAMES, PAD_NAMES,
    RefFrame, RefKind, RefMode, StabilityFrame, StateFrame, TrajRequest, backend_kind,
    daemon_flags, joint_flags, stability_method, traj_op, traj_status,
};
use hubo_ipc::{Endpoint, Instance, IpcError, JOINT_NAMES, NUM_SLOTS};
use numpy::{PyArray1, PyArray2};
use pyo3::create_exception;
use pyo3::exceptions::{PyException, PyKeyError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyList};

create_exception!(
    hubo,
    HuboError,
    PyException,
    "Any failure of the hubo package."
);
create_exception!(
    hubo,
    NoDaemon,
    HuboError,
    "No hubod runs on the instance (or it stopped, or its state is stale)."
);
create_exception!(
    hubo,
    Timeout,
    HuboError,
    "hubod did not answer (or publish) within the timeout."
);
create_exception!(
    hubo,
    Refused,
    HuboError,
    "hubod refused a command or trajectory; the message says why."
);
create_exception!(
    hubo,
    TrajectoryFailed,
    HuboError,
    "A trajectory ended without succeeding (aborted, cancelled or replaced)."
);

/// An `IpcError` as the Python exception a caller can catch by kind.
fn ipc_err(e: IpcError) -> PyErr {
    match e {
        IpcError::NoDaemon { .. } => NoDaemon::new_err(e.to_string()),
        IpcError::Timeout(_) => Timeout::new_err(e.to_string()),
        e => HuboError::new_err(e.to_string()),
    }
}

fn invalid(msg: impl Into<String>) -> PyErr {
    PyValueError::new_err(msg.into())
}

/// The slot of a joint name (Hubo-ACH's or OpenHubo's), or a `KeyError` that suggests names.
fn slot(name: &str) -> PyResult<usize> {
    hubo_ipc::joint_slot(name).map_err(|e| PyKeyError::new_err(e.to_string()))
}

/// A connection to the hubod of one instance.
///
/// Not shared between threads: each thread opens its own (`hubo.connect()`).
#[pyclass(unsendable, module = "hubo._hubo")]
pub struct Robot {
    instance: Instance,
    link: Link,
    /// The newest state seen, for `next_state`.
    last_seq: u64,
    /// Ids of requests sent by this connection.
    next_id: u64,
}

/// How a `Robot` reaches hubod.
enum Link {
    /// This machine's shared memory.
    Local(Box<Local>),
    /// A hubo-bridge over the network (shared with the poses made from it).
    Remote(Rc<RefCell<hubo_remote::Remote>>),
}

/// The shared-memory ports, opened as they are first needed.
struct Local {
    // Ports first: they drop before their node.
    state: hubo_ipc::StateReader,
    commands: Option<hubo_ipc::CommandClient>,
    trajs: Option<hubo_ipc::TrajClient>,
    stability: Option<hubo_ipc::StabilityReader>,
    endpoint: Endpoint,
}

/// A remote failure as a Python exception.
fn remote_err(e: anyhow::Error) -> PyErr {
    HuboError::new_err(format!("{e:#}"))
}

impl Robot {
    /// The next state within `timeout` (`None`: none came); a local one must be fresh.
    fn wait_frame(&mut self, timeout: Duration) -> PyResult<Option<StateFrame>> {
        let f = match &mut self.link {
            Link::Local(l) => l.state.wait(timeout).map_err(ipc_err)?,
            Link::Remote(r) => r
                .borrow_mut()
                .next_state(timeout)
                .map_err(remote_err)?
                .map(|b| *b),
        };
        if let Some(f) = &f {
            match &self.link {
                Link::Local(_) => hubo_tools::connect::check_live(f, &self.instance)
                    .map_err(|e| NoDaemon::new_err(e.to_string()))?,
                // Another machine's clock: the bridge stops passing on a stale hubod's states.
                Link::Remote(_) if f.daemon_flags & daemon_flags::STOPPING != 0 => {
                    return Err(NoDaemon::new_err(format!(
                        "hubod on instance '{}' has stopped",
                        self.instance.name()
                    )));
                }
                Link::Remote(_) => {}
            }
        }
        Ok(f)
    }

    fn current(&mut self, timeout: f64) -> PyResult<StateFrame> {
        let timeout = seconds(timeout, "timeout")?;
        let f = self.wait_frame(timeout)?.ok_or_else(|| match &self.link {
            Link::Local(_) => NoDaemon::new_err(format!(
                "no hubod is running on instance '{}' (its channels exist, but no state came within {timeout:?}); start it with `hubod`",
                self.instance.name()
            )),
            Link::Remote(_) => NoDaemon::new_err(format!(
                "no state through the bridge within {timeout:?}: is hubod running on instance '{}' beside it?",
                self.instance.name()
            )),
        })?;
        self.last_seq = self.last_seq.max(f.header.seq);
        Ok(f)
    }

    /// The local ports, or the refusal of `what` over the network.
    fn local(&mut self, what: &str) -> PyResult<&mut Local> {
        match &mut self.link {
            Link::Local(l) => Ok(l),
            Link::Remote(_) => Err(Refused::new_err(format!(
                "{what} works on hubod's machine only, not through hubo-bridge"
            ))),
        }
    }

    fn command(
        &mut self,
        py: Python<'_>,
        mut req: CommandRequest,
        timeout: f64,
    ) -> PyResult<String> {
        let timeout = seconds(timeout, "timeout")?;
        self.next_id += 1;
        req.id = self.next_id;
        let reply = match &mut self.link {
            Link::Local(l) => {
                if l.commands.is_none() {
                    l.commands = Some(l.endpoint.command_client().map_err(ipc_err)?);
                }
                let client = l.commands.as_mut().expect("opened above");
                without_gil(py, || client.call(req, timeout)).map_err(ipc_err)?
            }
            Link::Remote(r) => {
                let r = r.borrow();
                without_gil(py, || r.command(&req, timeout)).map_err(remote_err)?
            }
        };
        match reply.status() {
            Some(CommandStatus::Ok) => Ok(reply.message().to_owned()),
            Some(CommandStatus::Invalid) => Err(invalid(reply.message().to_owned())),
            _ => Err(Refused::new_err(reply.message().to_owned())),
        }
    }

    fn board(
        &mut self,
        py: Python<'_>,
        code: CommandCode,
        joint: i32,
        args: &[f64],
        timeout: f64,
    ) -> PyResult<String> {
        let mut req = CommandRequest::new(0, code, joint);
        req.args[..args.len()].copy_from_slice(args);
        self.command(py, req, timeout)
    }

    fn traj_call(&mut self, py: Python<'_>, mut req: Box<TrajRequest>) -> PyResult<(u64, String)> {
        self.next_id += 1;
        req.id = self.next_id;
        let l = self.local("a trajectory")?;
        if l.trajs.is_none() {
            l.trajs = Some(l.endpoint.traj_client().map_err(ipc_err)?);
        }
        let client = l.trajs.as_mut().expect("opened above");
        let reply =
            without_gil(py, || client.call(*req, Duration::from_secs(3))).map_err(ipc_err)?;
        match reply.status() {
            Some(CommandStatus::Ok) => Ok((reply.id, reply.message().to_owned())),
            _ => Err(Refused::new_err(reply.message().to_owned())),
        }
    }
}

/// Runs `f` with the GIL released, so other Python threads run while this one waits for hubod.
fn without_gil<T: Send, F: FnOnce() -> T>(py: Python<'_>, f: F) -> T {
    struct SameThread<F>(F);
    // SAFETY: iceoryx2's ports are single-threaded (`Rc` inside), hence not `Send`; but `detach`
    // runs its closure on this same thread before it returns, and its `Send` bound only keeps
    // GIL-bound references out of it, which these ports are not.
    unsafe impl<F> Send for SameThread<F> {}
    let job = SameThread(f);
    py.detach(move || {
        let job = job;
        (job.0)()
    })
}

/// A timeout in seconds, checked.
fn seconds(s: f64, what: &str) -> PyResult<Duration> {
    if s.is_finite() && (0.0..=3600.0).contains(&s) {
        Ok(Duration::from_secs_f64(s))
    } else {
        Err(invalid(format!("{what} = {s}: must be 0-3600 s")))
    }
}

/// A joint name or "all" as a command's joint field.
fn joint_or_all(joint: &str) -> PyResult<i32> {
    if joint.eq_ignore_ascii_case("all") {
        Ok(ALL_JOINTS)
    } else {
        Ok(slot(joint)? as i32)
    }
}

/// An index into `names` by name (or "all").
fn named(names: &[&str], name: &str, what: &str) -> PyResult<i32> {
    if name.eq_ignore_ascii_case("all") {
        return Ok(ALL_JOINTS);
    }
    names
        .iter()
        .position(|n| n.eq_ignore_ascii_case(name))
        .map(|i| i as i32)
        .ok_or_else(|| {
            invalid(format!(
                "'{name}' is not {what} ({} or all)",
                names.join(", ")
            ))
        })
}

fn on_off(on: bool) -> f64 {
    f64::from(u8::from(on))
}

#[pymethods]
impl Robot {
    /// Connects to hubod on `instance` (default: $HUBO_INSTANCE, else "hubo"): on this machine,
    /// or with `remote` ("tcp/HOST:7447", "tls/HOST:7447") through the hubo-bridge there, as
    /// `user` with the password in `password_file` (`tls_ca`: the CA of a tls/ bridge). Over the
    /// network every pose is a stream (held when the link drops); trajectories and lock-step
    /// are refused there.
    #[new]
    #[pyo3(signature = (instance=None, remote=None, user=None, password_file=None, tls_ca=None))]
    fn new(
        py: Python<'_>,
        instance: Option<&str>,
        remote: Option<&str>,
        user: Option<&str>,
        password_file: Option<std::path::PathBuf>,
        tls_ca: Option<String>,
    ) -> PyResult<Self> {
        let instance = Instance::resolve(instance).map_err(ipc_err)?;
        let link = match remote {
            None if user.is_some() || password_file.is_some() || tls_ca.is_some() => {
                return Err(invalid(
                    "user, password_file and tls_ca are for remote= (a hubo-bridge)",
                ));
            }
            None => {
                let endpoint = Endpoint::new(&instance, &format!("py-{}", std::process::id()))
                    .map_err(ipc_err)?;
                let state = endpoint.state_reader().map_err(ipc_err)?;
                Link::Local(Box::new(Local {
                    state,
                    commands: None,
                    trajs: None,
                    stability: None,
                    endpoint,
                }))
            }
            Some(endpoint) => {
                let credentials = match (user, password_file) {
                    (Some(user), Some(file)) => Some(hubo_remote::Credentials {
                        user: user.to_owned(),
                        password: hubo_remote::Credentials::password_from(&file)
                            .map_err(|e| invalid(format!("{e:#}")))?,
                    }),
                    (None, None) => None,
                    (Some(_), None) => return Err(invalid("user needs password_file")),
                    (None, Some(_)) => return Err(invalid("password_file needs user")),
                };
                let tls = hubo_remote::Tls {
                    root_ca: tls_ca,
                    ..hubo_remote::Tls::default()
                };
                let name = instance.name().to_owned();
                let r = py
                    .detach(|| {
                        hubo_remote::Remote::connect(endpoint, &name, credentials.as_ref(), &tls)
                    })
                    .map_err(|e| NoDaemon::new_err(format!("{e:#}")))?;
                Link::Remote(Rc::new(RefCell::new(r)))
            }
        };
        Ok(Self {
            instance,
            link,
            last_seq: 0,
            next_id: 0,
        })
    }

    /// Whether this connection goes through a hubo-bridge (else: this machine's shared memory).
    #[getter]
    fn remote(&self) -> bool {
        matches!(self.link, Link::Remote(_))
    }

    /// The link to a remote bridge: round trip (a fresh ping), states received and missed, drop
    /// rate; None on this machine.
    fn link_stats(&mut self, py: Python<'_>) -> PyResult<Option<Py<PyDict>>> {
        let Link::Remote(r) = &self.link else {
            return Ok(None);
        };
        let mut r = r.borrow_mut();
        let _ = without_gil(py, || r.ping(Duration::from_secs(1)));
        let l = r.link();
        let d = PyDict::new(py);
        d.set_item("rtt_s", l.rtt_s)?;
        d.set_item("received", l.received)?;
        d.set_item("missed", l.missed)?;
        d.set_item("drop_rate", l.drop_rate())?;
        Ok(Some(d.unbind()))
    }

    /// The instance's name.
    #[getter]
    fn instance(&self) -> String {
        self.instance.name().to_owned()
    }

    /// The latest state (waits up to `timeout` s for the first one). Raises `NoDaemon` when
    /// hubod is not running, stopped, or its state is stale.
    #[pyo3(signature = (timeout=1.0))]
    fn state(&mut self, py: Python<'_>, timeout: f64) -> PyResult<State> {
        let f = without_gil(py, || self.current(timeout))?;
        Ok(State::new(f))
    }

    /// Blocks until a state newer than the last one this connection saw (or than `after`, a
    /// cycle number) arrives; `Timeout` after `timeout` s.
    #[pyo3(signature = (after=None, timeout=1.0))]
    fn next_state(&mut self, py: Python<'_>, after: Option<u64>, timeout: f64) -> PyResult<State> {
        let wait = seconds(timeout, "timeout")?;
        let after = after.unwrap_or(self.last_seq);
        let deadline = Instant::now() + wait;
        loop {
            let left = deadline.saturating_duration_since(Instant::now());
            let got = without_gil(py, || self.wait_frame(left))?;
            match got {
                Some(f) if f.header.seq > after || f.header.seq < after.saturating_sub(1 << 32) => {
                    self.last_seq = f.header.seq;
                    return Ok(State::new(f));
                }
                _ if left.is_zero() => {
                    return Err(Timeout::new_err(format!(
                        "no state newer than cycle {after} from hubod on instance '{}' within {timeout} s",
                        self.instance.name()
                    )));
                }
                _ => {}
            }
            py.check_signals()?;
        }
    }

    /// A set-point pose: goals set by joint name are held until replaced
    /// (`p = robot.pose(); p["REP"] = -1.57; p.send()`).
    fn pose(&mut self, py: Python<'_>) -> PyResult<Pose> {
        Pose::open(self, py, RefKind::Setpoint)
    }

    /// A stream: like a pose, but hubod holds its joints where they are when it stops sending
    /// for longer than hubod's `safety.ref_timeout_s` (send every cycle or so).
    fn stream(&mut self, py: Python<'_>) -> PyResult<Pose> {
        Pose::open(self, py, RefKind::Stream)
    }

    /// Joins hubod's lock-step (`hubod --clock lockstep`) as a controller hubod waits for; see
    /// `Lockstep`. Raises `Refused` if hubod runs in real time or every lock-step slot is taken.
    #[pyo3(signature = (timeout=2.0))]
    fn lockstep(&mut self, py: Python<'_>, timeout: f64) -> PyResult<Lockstep> {
        Lockstep::join(self, py, timeout)
    }

    /// E-stop: every joint holds where it is; references are refused until `release()`.
    #[pyo3(signature = (timeout=2.0))]
    fn estop(&mut self, py: Python<'_>, timeout: f64) -> PyResult<String> {
        self.board(py, CommandCode::EStop, ALL_JOINTS, &[], timeout)
    }

    /// Leaves e-stop (joints keep holding until a new reference arrives).
    #[pyo3(signature = (timeout=2.0))]
    fn release(&mut self, py: Python<'_>, timeout: f64) -> PyResult<String> {
        self.board(py, CommandCode::Release, ALL_JOINTS, &[], timeout)
    }

    /// Board command: find `joint`'s home switch (or "all"'s).
    #[pyo3(signature = (joint, timeout=2.0))]
    fn home(&mut self, py: Python<'_>, joint: &str, timeout: f64) -> PyResult<String> {
        self.board(py, CommandCode::Home, joint_or_all(joint)?, &[], timeout)
    }

    /// Board command: position control on or off (on: homed joints only).
    #[pyo3(signature = (joint, on, timeout=2.0))]
    fn ctrl(&mut self, py: Python<'_>, joint: &str, on: bool, timeout: f64) -> PyResult<String> {
        let code = if on {
            CommandCode::CtrlOn
        } else {
            CommandCode::CtrlOff
        };
        self.board(py, code, joint_or_all(joint)?, &[], timeout)
    }

    /// Board command: zero a faulted joint's encoder and reset its faults.
    #[pyo3(signature = (joint, timeout=2.0))]
    fn zero(&mut self, py: Python<'_>, joint: &str, timeout: f64) -> PyResult<String> {
        self.board(
            py,
            CommandCode::ZeroEncoder,
            slot(joint)? as i32,
            &[],
            timeout,
        )
    }

    /// Board command: null an FT sensor (RHFT, LHFT, RFFT, LFFT or "all").
    #[pyo3(signature = (sensor, timeout=2.0))]
    fn null_ft(&mut self, py: Python<'_>, sensor: &str, timeout: f64) -> PyResult<String> {
        let s = named(&FT_NAMES, sensor, "an FT sensor")?;
        self.board(py, CommandCode::NullFt, s, &[], timeout)
    }

    /// Board command: null the IMU.
    #[pyo3(signature = (timeout=2.0))]
    fn null_imu(&mut self, py: Python<'_>, timeout: f64) -> PyResult<String> {
        self.board(py, CommandCode::NullImu, ALL_JOINTS, &[], timeout)
    }

    /// Board command: null a foot tilt sensor (TILT_R, TILT_L or "all").
    #[pyo3(signature = (sensor, timeout=2.0))]
    fn null_tilt(&mut self, py: Python<'_>, sensor: &str, timeout: f64) -> PyResult<String> {
        let s = named(&IMU_NAMES[..2], sensor, "a foot tilt sensor")?;
        self.board(py, CommandCode::NullTilt, s, &[], timeout)
    }

    /// Board command: initialise `joint`'s board (or "all" boards).
    #[pyo3(signature = (joint, timeout=2.0))]
    fn init(&mut self, py: Python<'_>, joint: &str, timeout: f64) -> PyResult<String> {
        self.board(
            py,
            CommandCode::InitBoard,
            joint_or_all(joint)?,
            &[],
            timeout,
        )
    }

    /// Board command: motor driver (FET) of `joint`'s board on or off.
    #[pyo3(signature = (joint, on, timeout=2.0))]
    fn fet(&mut self, py: Python<'_>, joint: &str, on: bool, timeout: f64) -> PyResult<String> {
        self.board(
            py,
            CommandCode::Fet,
            joint_or_all(joint)?,
            &[on_off(on)],
            timeout,
        )
    }

    /// Board command: beep `joint`'s board for `seconds` (0.1-25.5).
    #[pyo3(signature = (joint, seconds=0.5, timeout=2.0))]
    fn beep(
        &mut self,
        py: Python<'_>,
        joint: &str,
        seconds: f64,
        timeout: f64,
    ) -> PyResult<String> {
        self.board(
            py,
            CommandCode::Beep,
            slot(joint)? as i32,
            &[seconds],
            timeout,
        )
    }

    /// Board command: sound alarm 1-4 on `joint`'s board, or silence it (0).
    #[pyo3(signature = (joint, sound, timeout=2.0))]
    fn alarm(&mut self, py: Python<'_>, joint: &str, sound: f64, timeout: f64) -> PyResult<String> {
        self.board(
            py,
            CommandCode::Alarm,
            slot(joint)? as i32,
            &[sound],
            timeout,
        )
    }

    /// Board command: `joint`'s position-loop gains (the board's integers), or its current
    /// loop's with `current=True`. Refused in e-stop.
    #[pyo3(signature = (joint, kp, ki, kd, current=false, timeout=2.0))]
    #[allow(clippy::too_many_arguments)] // the command's fields, as keywords
    fn gains(
        &mut self,
        py: Python<'_>,
        joint: &str,
        kp: f64,
        ki: f64,
        kd: f64,
        current: bool,
        timeout: f64,
    ) -> PyResult<String> {
        let args = [kp, ki, kd, on_off(current)];
        self.board(py, CommandCode::Gains, slot(joint)? as i32, &args, timeout)
    }

    /// Board command: compliance of `joint` on or off; `kp`, `kd`, `max_pwm` (all three)
    /// override the CAN table's gains.
    #[pyo3(signature = (joint, on, kp=None, kd=None, max_pwm=None, timeout=2.0))]
    #[allow(clippy::too_many_arguments)] // the command's fields, as keywords
    fn comply(
        &mut self,
        py: Python<'_>,
        joint: &str,
        on: bool,
        kp: Option<f64>,
        kd: Option<f64>,
        max_pwm: Option<f64>,
        timeout: f64,
    ) -> PyResult<String> {
        let args = match (kp, kd, max_pwm) {
            (Some(kp), Some(kd), Some(m)) => [on_off(on), kp, kd, m, 1.0],
            (None, None, None) => [on_off(on), 0.0, 0.0, 0.0, 0.0],
            _ => return Err(invalid("comply: give kp, kd and max_pwm together, or none")),
        };
        self.board(py, CommandCode::Comply, slot(joint)? as i32, &args, timeout)
    }

    /// Pushes the simulated robot's torso: an impulse, world frame, N·s (sim backend only).
    #[pyo3(signature = (x=0.0, y=0.0, z=0.0, timeout=2.0))]
    fn push(&mut self, py: Python<'_>, x: f64, y: f64, z: f64, timeout: f64) -> PyResult<String> {
        self.board(py, CommandCode::Push, ALL_JOINTS, &[x, y, z], timeout)
    }

    /// Sends a trajectory (a file's text: CSV `t,JOINT,...`, TOML or JSON; `name` is the file
    /// it came from, whose extension picks the format, and labels its errors) for hubod to run in
    /// its loop. Returns its id; hubod's refusal raises `Refused`.
    #[pyo3(signature = (text, name="trajectory.csv", goal_time=1.0))]
    fn run_trajectory(
        &mut self,
        py: Python<'_>,
        text: &str,
        name: &str,
        goal_time: f64,
    ) -> PyResult<u64> {
        if !(goal_time.is_finite() && (0.0..=60.0).contains(&goal_time)) {
            return Err(invalid(format!("goal_time = {goal_time}: must be 0-60 s")));
        }
        let t = hubo_model::Trajectory::parse(text, name).map_err(|e| invalid(e.to_string()))?;
        let req = t.to_request(goal_time).map_err(|e| invalid(e.reason))?;
        let (id, _) = self.traj_call(py, req)?;
        Ok(id)
    }

    /// Validates a trajectory against hubod's limits and current position without running it;
    /// returns hubod's summary, or raises `Refused` with the reason.
    #[pyo3(signature = (text, name="trajectory.csv"))]
    fn check_trajectory(&mut self, py: Python<'_>, text: &str, name: &str) -> PyResult<String> {
        let t = hubo_model::Trajectory::parse(text, name).map_err(|e| invalid(e.to_string()))?;
        let mut req = t.to_request(1.0).map_err(|e| invalid(e.reason))?;
        req.op = traj_op::CHECK;
        Ok(self.traj_call(py, req)?.1)
    }

    /// Cancels every running trajectory: their joints hold where they are.
    fn cancel_trajectory(&mut self, py: Python<'_>) -> PyResult<String> {
        Ok(self.traj_call(py, TrajRequest::boxed(traj_op::CANCEL))?.1)
    }

    /// Waits until trajectory `id` ends; `progress(time_s, duration_s, point)` is called on each
    /// new state meanwhile. Returns its final record (a dict) when it succeeded; raises
    /// `TrajectoryFailed` (the record in its message) when it did not.
    #[pyo3(signature = (id, progress=None, timeout=None))]
    fn wait_trajectory(
        &mut self,
        py: Python<'_>,
        id: u64,
        progress: Option<Py<PyAny>>,
        timeout: Option<f64>,
    ) -> PyResult<Py<PyDict>> {
        let deadline = timeout
            .map(|t| seconds(t, "timeout").map(|d| Instant::now() + d))
            .transpose()?;
        let started = Instant::now();
        let mut seen = false;
        loop {
            let f = without_gil(py, || self.current(2.0))?;
            let seq = f.header.seq;
            match f.traj.iter().find(|t| t.id == id) {
                None if seen => {
                    return Err(TrajectoryFailed::new_err(format!(
                        "trajectory {id} was replaced, and its record with it"
                    )));
                }
                None if started.elapsed() > Duration::from_secs(5) => {
                    return Err(HuboError::new_err(format!(
                        "hubod did not start trajectory {id}"
                    )));
                }
                None => {}
                Some(t) => {
                    seen = true;
                    if let Some(cb) = &progress {
                        cb.call1(py, (t.time_s, t.duration_s, t.point))?;
                    }
                    if t.status != traj_status::RUNNING {
                        let d = traj_dict(py, t)?;
                        if t.status == traj_status::SUCCEEDED {
                            return Ok(d);
                        }
                        return Err(TrajectoryFailed::new_err(format!(
                            "trajectory {id} {}",
                            traj_text(t)
                        )));
                    }
                }
            }
            if deadline.is_some_and(|d| Instant::now() > d) {
                return Err(Timeout::new_err(format!(
                    "trajectory {id} still running after the timeout"
                )));
            }
            py.check_signals()?;
            // The next state, not the same one again.
            without_gil(py, || {
                let until = Instant::now() + Duration::from_secs(1);
                while Instant::now() < until {
                    match self.wait_frame(Duration::from_millis(200)) {
                        Ok(Some(n)) if n.header.seq != seq => return,
                        Ok(_) => {}
                        Err(_) => return,
                    }
                }
            });
        }
    }

    /// The latest result of hubo-stability (thesis ch. 6) as a dict; raises `HuboError` when no
    /// stability process runs, `Timeout` when none came within `timeout` s.
    #[pyo3(signature = (timeout=1.0))]
    fn stability(&mut self, py: Python<'_>, timeout: f64) -> PyResult<Py<PyDict>> {
        let wait = seconds(timeout, "timeout")?;
        let got = match &mut self.link {
            Link::Local(l) => {
                if l.stability.is_none() {
                    l.stability = Some(l.endpoint.stability_reader().map_err(ipc_err)?);
                }
                let reader = l.stability.as_ref().expect("opened above");
                without_gil(py, || reader.wait(wait)).map_err(ipc_err)?
            }
            Link::Remote(r) => {
                let r = r.borrow();
                without_gil(py, || r.stability(wait)).map_err(remote_err)?
            }
        };
        let f =
            got.ok_or_else(|| Timeout::new_err(format!("no stability result within {timeout} s")))?;
        stability_dict(py, &f)
    }
}

fn traj_text(t: &hubo_ipc::wire::TrajState) -> String {
    let status = traj_status::NAMES
        .get(t.status as usize)
        .copied()
        .unwrap_or("?");
    if t.error_slot >= 0 {
        format!(
            "{status} after {:.2} s: {} was {:.4} rad from where it should be (tolerance broken); the joints hold",
            t.time_s, JOINT_NAMES[t.error_slot as usize], t.error
        )
    } else {
        format!("{status} after {:.2} s", t.time_s)
    }
}

fn traj_dict(py: Python<'_>, t: &hubo_ipc::wire::TrajState) -> PyResult<Py<PyDict>> {
    let d = PyDict::new(py);
    d.set_item("id", t.id)?;
    d.set_item(
        "status",
        traj_status::NAMES
            .get(t.status as usize)
            .copied()
            .unwrap_or("?"),
    )?;
    d.set_item("point", t.point)?;
    d.set_item("time_s", t.time_s)?;
    d.set_item("duration_s", t.duration_s)?;
    let joint = (t.error_slot >= 0).then(|| JOINT_NAMES[t.error_slot as usize]);
    d.set_item("error_joint", joint)?;
    d.set_item("error_rad", joint.map(|_| t.error))?;
    Ok(d.unbind())
}

fn stability_dict(py: Python<'_>, f: &StabilityFrame) -> PyResult<Py<PyDict>> {
    let d = PyDict::new(py);
    d.set_item("seq", f.header.seq)?;
    d.set_item("state_seq", f.state_seq)?;
    d.set_item("contacts", f.contacts)?;
    d.set_item("bodies", f.bodies)?;
    d.set_item("zmp", (f.zmp_available != 0).then_some(f.zmp.to_vec()))?;
    d.set_item("cop", (f.cop_available != 0).then_some(f.cop.to_vec()))?;
    d.set_item("required", f.required.to_vec())?;
    let methods = PyDict::new(py);
    for (k, m) in f.methods.iter().enumerate() {
        if m.ran == 0 {
            continue;
        }
        let e = PyDict::new(py);
        e.set_item("stable", m.stable != 0)?;
        e.set_item("margin", m.margin)?;
        e.set_item("scale", m.scale)?;
        e.set_item("compute_s", m.compute_ns as f64 * 1e-9)?;
        methods.set_item(stability_method::NAMES[k], e)?;
    }
    d.set_item("methods", methods)?;
    Ok(d.unbind())
}

/// Goals by joint name, sent as one masked reference frame: only the joints set here move;
/// other clients' joints are left alone. Every value is checked before it is sent (a number,
/// inside the joint's limits, a joint this robot has), so a bad one raises here instead of
/// being dropped by hubod.
#[pyclass(unsendable, module = "hubo._hubo")]
pub struct Pose {
    sender: PoseSender,
    frame: RefFrame,
    /// The robot's joints and limits (from its state when the pose was made).
    limits: [Option<(f64, f64)>; NUM_SLOTS],
    mode: RefMode,
}

/// Where a pose goes.
enum PoseSender {
    /// A sender of its own, on a node of its own: a pose may outlive the robot it came from.
    Local(Box<(hubo_ipc::RefSender, Endpoint)>),
    /// Through the robot's bridge (which makes it a stream).
    Remote(Rc<RefCell<hubo_remote::Remote>>),
}

impl Pose {
    fn open(robot: &mut Robot, py: Python<'_>, kind: RefKind) -> PyResult<Self> {
        let f = without_gil(py, || robot.current(1.0))?;
        let limits = limits_of(&f);
        robot.next_id += 1;
        let sender = match &robot.link {
            Link::Local(_) => {
                let endpoint = Endpoint::new(
                    &robot.instance,
                    &format!("py-pose-{}-{}", std::process::id(), robot.next_id),
                )
                .map_err(ipc_err)?;
                let sender = endpoint.ref_sender().map_err(ipc_err)?;
                PoseSender::Local(Box::new((sender, endpoint)))
            }
            Link::Remote(r) => PoseSender::Remote(r.clone()),
        };
        Ok(Self {
            sender,
            frame: RefFrame::empty(kind),
            limits,
            mode: RefMode::Filter,
        })
    }
}

#[pymethods]
impl Pose {
    /// Sets `joint`'s goal, rad. Raises `KeyError` for an unknown joint, `ValueError` for a
    /// joint this robot lacks, a value that is not a finite number, or one outside its limits.
    fn __setitem__(&mut self, joint: &str, value: f64) -> PyResult<()> {
        let s = checked_goal(&self.limits, joint, value)?;
        self.frame.set(s, value, self.mode);
        Ok(())
    }

    /// The goal set for `joint` (KeyError if none is set).
    fn __getitem__(&self, joint: &str) -> PyResult<f64> {
        let s = slot(joint)?;
        if self.frame.mask & (1 << s) == 0 {
            return Err(PyKeyError::new_err(format!(
                "no goal set for {}",
                JOINT_NAMES[s]
            )));
        }
        Ok(self.frame.value[s])
    }

    /// "filter" (default: hubod's reference filter smooths the way) or "direct" (straight to
    /// the goal, still velocity-limited), for joints set from now on.
    #[getter]
    fn mode(&self) -> &'static str {
        match self.mode {
            RefMode::Direct => "direct",
            _ => "filter",
        }
    }

    #[setter]
    fn set_mode(&mut self, mode: &str) -> PyResult<()> {
        self.mode = match mode {
            "filter" => RefMode::Filter,
            "direct" => RefMode::Direct,
            m => return Err(invalid(format!("mode '{m}': must be 'filter' or 'direct'"))),
        };
        Ok(())
    }

    /// The joints with a goal set.
    fn joints(&self) -> Vec<&'static str> {
        (0..NUM_SLOTS)
            .filter(|s| self.frame.mask & (1 << s) != 0)
            .map(|s| JOINT_NAMES[s])
            .collect()
    }

    /// Forgets every goal set so far.
    fn clear(&mut self) {
        self.frame.mask = 0;
    }

    /// Sends the goals set so far (a stream: call it every cycle or so).
    fn send(&mut self) -> PyResult<()> {
        match &mut self.sender {
            PoseSender::Local(port) => port.0.send(&self.frame).map_err(ipc_err),
            PoseSender::Remote(r) => r.borrow_mut().send_ref(&self.frame).map_err(remote_err),
        }
    }
}

/// The slot of `joint` if `value` may be its goal: a joint of this robot (`limits`), a finite
/// number, inside its limits; otherwise the error that says which.
fn checked_goal(
    limits: &[Option<(f64, f64)>; NUM_SLOTS],
    joint: &str,
    value: f64,
) -> PyResult<usize> {
    let s = slot(joint)?;
    let name = JOINT_NAMES[s];
    let Some((lo, hi)) = limits[s] else {
        return Err(invalid(format!("joint {name}: not a joint of this robot")));
    };
    if !value.is_finite() {
        return Err(invalid(format!(
            "joint {name} = {value}: not a finite number"
        )));
    }
    if !(lo..=hi).contains(&value) {
        return Err(invalid(format!(
            "joint {name} = {value}: outside its limits [{lo}, {hi}] rad"
        )));
    }
    Ok(s)
}

/// The joints a state says the robot has, with their limits.
fn limits_of(f: &StateFrame) -> [Option<(f64, f64)>; NUM_SLOTS] {
    let mut limits = [None; NUM_SLOTS];
    for (s, j) in f.joints.iter().enumerate() {
        if j.flags & joint_flags::ACTIVE != 0 {
            limits[s] = Some((j.lower, j.upper));
        }
    }
    limits
}

/// A controller in lock-step with hubod (`hubod --clock lockstep`): hubod begins each cycle only
/// when this client answered the last state, so it sees every state, and the goals it sets before
/// `step()` land in the next cycle, as they would in real time. A simulated run is deterministic.
///
/// ```python
/// with robot.lockstep() as ls:
///     s = ls.step()                      # the first state
///     for _ in range(1000):
///         ls["LAP"] = 0.001 * s.ft[3, 4] # goals from this state...
///         s = ls.step()                  # ...answer it; the next state
/// ```
/// A state that does not follow the last one raises (hubod dropped this client: it did not
/// answer within `lockstep.answer_timeout_s`); leaving (or the end of `with`) lets hubod run on
/// without it.
#[pyclass(unsendable, module = "hubo._hubo")]
pub struct Lockstep {
    sender: hubo_ipc::RefSender,
    commands: hubo_ipc::CommandClient,
    state: hubo_ipc::StateReader,
    frame: RefFrame,
    token: u64,
    last: Option<u64>,
    limits: [Option<(f64, f64)>; NUM_SLOTS],
    mode: RefMode,
    joined: bool,
    _endpoint: Endpoint,
}

impl Lockstep {
    fn join(robot: &mut Robot, py: Python<'_>, timeout: f64) -> PyResult<Self> {
        let wait = seconds(timeout, "timeout")?;
        robot.local("lock-step")?;
        robot.next_id += 1;
        let endpoint = Endpoint::new(
            &robot.instance,
            &format!("py-lockstep-{}-{}", std::process::id(), robot.next_id),
        )
        .map_err(ipc_err)?;
        let sender = endpoint.ref_sender().map_err(ipc_err)?;
        let mut commands = endpoint.command_client().map_err(ipc_err)?;
        let state = endpoint.state_reader().map_err(ipc_err)?;
        // Unique among this hubod's clients: the process and the clock, within 2^53, never 0.
        let token = (((u64::from(std::process::id()) << 32) ^ hubo_ipc::monotonic_ns())
            & ((1 << 53) - 1))
            | 1;
        let mut req = CommandRequest::new(robot.next_id, CommandCode::Lockstep, ALL_JOINTS);
        req.args[0] = 1.0;
        req.args[1] = token as f64;
        let reply = without_gil(py, || commands.call(req, wait)).map_err(ipc_err)?;
        match reply.status() {
            Some(CommandStatus::Ok) => {}
            Some(CommandStatus::Invalid) => return Err(invalid(reply.message().to_owned())),
            _ => return Err(Refused::new_err(reply.message().to_owned())),
        }
        let mut frame = RefFrame::empty(RefKind::Stream);
        frame.lockstep_token = token;
        Ok(Self {
            sender,
            commands,
            state,
            frame,
            token,
            last: None,
            limits: [None; NUM_SLOTS],
            mode: RefMode::Filter,
            joined: true,
            _endpoint: endpoint,
        })
    }

    fn leave_now(&mut self, timeout: Duration) -> Result<(), IpcError> {
        if !self.joined {
            return Ok(());
        }
        self.joined = false;
        let mut req = CommandRequest::new(0, CommandCode::Lockstep, ALL_JOINTS);
        req.args[1] = self.token as f64;
        self.commands.call(req, timeout).map(|_| ())
    }
}

impl Drop for Lockstep {
    /// A client that goes away leaves, so hubod does not wait for it.
    fn drop(&mut self) {
        let _ = self.leave_now(Duration::from_millis(500));
    }
}

#[pymethods]
impl Lockstep {
    /// Sets `joint`'s goal for the next cycle, rad (checked as a pose's is). Goals stay set and
    /// go with every answer.
    fn __setitem__(&mut self, joint: &str, value: f64) -> PyResult<()> {
        if self.last.is_none() {
            return Err(invalid(
                "no state yet: call step() first (its limits check the goals)",
            ));
        }
        let s = checked_goal(&self.limits, joint, value)?;
        self.frame.set(s, value, self.mode);
        Ok(())
    }

    /// "filter" (default) or "direct", for joints set from now on.
    #[getter]
    fn mode(&self) -> &'static str {
        match self.mode {
            RefMode::Direct => "direct",
            _ => "filter",
        }
    }

    #[setter]
    fn set_mode(&mut self, mode: &str) -> PyResult<()> {
        self.mode = match mode {
            "filter" => RefMode::Filter,
            "direct" => RefMode::Direct,
            m => return Err(invalid(format!("mode '{m}': must be 'filter' or 'direct'"))),
        };
        Ok(())
    }

    /// The last state's cycle number (None before the first step).
    #[getter]
    fn seq(&self) -> Option<u64> {
        self.last
    }

    /// Answers the last state with the goals set so far, then waits for the next state (at the
    /// first step: any new one). Raises `HuboError` if a state was skipped (hubod dropped this
    /// client), `Timeout` if none came within `timeout` s.
    #[pyo3(signature = (timeout=10.0))]
    fn step(&mut self, py: Python<'_>, timeout: f64) -> PyResult<State> {
        if !self.joined {
            return Err(HuboError::new_err("this lock-step client has left"));
        }
        let wait = seconds(timeout, "timeout")?;
        if let Some(seq) = self.last {
            self.frame.answers_seq = seq;
            self.sender.send(&self.frame).map_err(ipc_err)?;
        }
        let after = self.last.unwrap_or(0);
        let deadline = Instant::now() + wait;
        let f = loop {
            let left = deadline.saturating_duration_since(Instant::now());
            let reader = &self.state;
            match without_gil(py, || reader.wait(left.min(Duration::from_millis(200)))) {
                Ok(Some(f)) if f.header.seq > after => break f,
                Ok(_) if left.is_zero() => {
                    return Err(Timeout::new_err(format!(
                        "no state after cycle {after} within {timeout} s (is hubod running, in lock-step?)"
                    )));
                }
                Ok(_) => {}
                Err(e) => return Err(ipc_err(e)),
            }
            py.check_signals()?;
        };
        if let Some(seq) = self.last
            && f.header.seq != seq + 1
        {
            return Err(HuboError::new_err(format!(
                "state {} came after state {seq}: {} skipped, so hubod dropped this client (it did not answer within lockstep.answer_timeout_s)",
                f.header.seq,
                f.header.seq - seq - 1
            )));
        }
        if self.last.is_none() {
            self.limits = limits_of(&f);
        }
        self.last = Some(f.header.seq);
        Ok(State::new(f))
    }

    /// Leaves lock-step: hubod runs on without waiting for this client.
    fn leave(&mut self, py: Python<'_>) -> PyResult<()> {
        without_gil(py, || self.leave_now(Duration::from_secs(2))).map_err(ipc_err)
    }

    fn __enter__(slf: PyRef<'_, Self>) -> PyRef<'_, Self> {
        slf
    }

    fn __exit__(
        &mut self,
        py: Python<'_>,
        _kind: Option<Py<PyAny>>,
        _value: Option<Py<PyAny>>,
        _traceback: Option<Py<PyAny>>,
    ) -> PyResult<bool> {
        self.leave(py)?;
        Ok(false)
    }
}

/// One state frame of hubod: the robot and the loop in one cycle.
#[pyclass(frozen, module = "hubo._hubo")]
pub struct State {
    f: Box<StateFrame>,
}

impl State {
    fn new(f: StateFrame) -> Self {
        Self { f: Box::new(f) }
    }

    fn column(
        &self,
        py: Python<'_>,
        pick: impl Fn(&hubo_ipc::wire::JointState) -> f64,
    ) -> Py<PyArray1<f64>> {
        let v: Vec<f64> = self.f.joints.iter().map(pick).collect();
        PyArray1::from_vec(py, v).unbind()
    }
}

#[pymethods]
impl State {
    /// The cycle number.
    #[getter]
    fn seq(&self) -> u64 {
        self.f.header.seq
    }

    /// CLOCK_MONOTONIC when hubod published it, ns.
    #[getter]
    fn stamp_ns(&self) -> u64 {
        self.f.header.stamp_ns
    }

    /// Robot time, s (simulated time in lock-step).
    #[getter]
    fn robot_time(&self) -> f64 {
        self.f.robot_time_ns as f64 * 1e-9
    }

    /// When this hubod started (CLOCK_MONOTONIC, ns): another value means another run.
    #[getter]
    fn started_ns(&self) -> u64 {
        self.f.started_ns
    }

    /// "kinematic", "sim" or "can".
    #[getter]
    fn backend(&self) -> &'static str {
        backend_kind::name(self.f.backend)
    }

    /// The daemon's flags by name (running, estop, sched_fifo, lockstep, ...).
    #[getter]
    fn flags(&self) -> Vec<&'static str> {
        hubo_tools::show::daemon_flag_names(self.f.daemon_flags)
    }

    /// Whether e-stop is engaged.
    #[getter]
    fn estop(&self) -> bool {
        self.f.daemon_flags & daemon_flags::ESTOP != 0
    }

    /// Joint names by slot (Hubo-ACH's order; every array below is indexed the same way).
    #[getter]
    fn joint_names(&self) -> Vec<&'static str> {
        JOINT_NAMES.to_vec()
    }

    /// Measured positions, rad, by slot.
    #[getter]
    fn positions(&self, py: Python<'_>) -> Py<PyArray1<f64>> {
        self.column(py, |j| j.position)
    }

    /// Measured velocities, rad/s, by slot.
    #[getter]
    fn velocities(&self, py: Python<'_>) -> Py<PyArray1<f64>> {
        self.column(py, |j| j.velocity)
    }

    /// Commands sent to the backend this cycle, rad.
    #[getter]
    fn commands(&self, py: Python<'_>) -> Py<PyArray1<f64>> {
        self.column(py, |j| j.command)
    }

    /// Goals (the last accepted, clamped references), rad.
    #[getter]
    fn goals(&self, py: Python<'_>) -> Py<PyArray1<f64>> {
        self.column(py, |j| j.goal)
    }

    /// Motor currents, A (where measured: the can backend).
    #[getter]
    fn currents(&self, py: Python<'_>) -> Py<PyArray1<f64>> {
        self.column(py, |j| j.current)
    }

    /// Lower limits hubod enforces, rad.
    #[getter]
    fn lower(&self, py: Python<'_>) -> Py<PyArray1<f64>> {
        self.column(py, |j| j.lower)
    }

    /// Upper limits hubod enforces, rad.
    #[getter]
    fn upper(&self, py: Python<'_>) -> Py<PyArray1<f64>> {
        self.column(py, |j| j.upper)
    }

    /// Whether the robot has each slot's joint.
    #[getter]
    fn active(&self, py: Python<'_>) -> Py<PyArray1<bool>> {
        let v: Vec<bool> = self
            .f
            .joints
            .iter()
            .map(|j| j.flags & joint_flags::ACTIVE != 0)
            .collect();
        PyArray1::from_vec(py, v).unbind()
    }

    /// One joint as a dict (goal, command, position, velocity, limits, current, flags).
    fn joint(&self, py: Python<'_>, name: &str) -> PyResult<Py<PyDict>> {
        let s = slot(name)?;
        let j = &self.f.joints[s];
        let d = PyDict::new(py);
        d.set_item("name", JOINT_NAMES[s])?;
        d.set_item("goal", j.goal)?;
        d.set_item("command", j.command)?;
        d.set_item("position", j.position)?;
        d.set_item("velocity", j.velocity)?;
        d.set_item("lower", j.lower)?;
        d.set_item("upper", j.upper)?;
        d.set_item("max_velocity", j.max_velocity)?;
        d.set_item("current", j.current)?;
        d.set_item("temperature", j.temperature)?;
        d.set_item("flags", hubo_tools::show::joint_flag_names(j.flags))?;
        Ok(d.unbind())
    }

    /// FT wrenches (raw), rows RHFT, LHFT, RFFT, LFFT: fx, fy, fz (N), tx, ty, tz (N·m);
    /// NaN rows for sensors the backend does not measure.
    #[getter]
    fn ft(&self, py: Python<'_>) -> PyResult<Py<PyArray2<f64>>> {
        let rows: Vec<Vec<f64>> = self
            .f
            .ft
            .iter()
            .map(|s| {
                if s.available == 0 {
                    vec![f64::NAN; 6]
                } else {
                    s.force.iter().chain(&s.torque).copied().collect()
                }
            })
            .collect();
        Ok(PyArray2::from_vec2(py, &rows)?.unbind())
    }

    /// IMUs (raw), rows TILT_R, TILT_L, IMU: ax, ay, az (m/s², or the tilt angles on Hubo's
    /// boards), gx, gy, gz (rad/s); NaN rows where not measured.
    #[getter]
    fn imu(&self, py: Python<'_>) -> PyResult<Py<PyArray2<f64>>> {
        let rows: Vec<Vec<f64>> = self
            .f
            .imu
            .iter()
            .map(|s| {
                if s.available == 0 {
                    vec![f64::NAN; 6]
                } else {
                    s.accel.iter().chain(&s.gyro).copied().collect()
                }
            })
            .collect();
        Ok(PyArray2::from_vec2(py, &rows)?.unbind())
    }

    /// Contact points per pad ({pad: [(x, y, z, force_n), ...]}, pad frame), where the backend
    /// senses them (the simulator); pads it does not sense are left out.
    #[getter]
    fn contacts(&self, py: Python<'_>) -> PyResult<Py<PyDict>> {
        let d = PyDict::new(py);
        for (k, pad) in self.f.contacts.iter().enumerate() {
            if pad.available == 0 {
                continue;
            }
            let n = (pad.count as usize).min(pad.points.len());
            let pts = PyList::empty(py);
            for p in &pad.points[..n] {
                pts.append((p.position[0], p.position[1], p.position[2], p.force))?;
            }
            d.set_item(PAD_NAMES[k], pts)?;
        }
        Ok(d.unbind())
    }

    /// The loop's timing this cycle (ns figures and counters), as a dict.
    #[getter]
    fn timing(&self, py: Python<'_>) -> PyResult<Py<PyDict>> {
        let t = &self.f.timing;
        let d = PyDict::new(py);
        for (k, v) in [
            ("period_ns", t.period_ns as i64),
            ("wake_latency_ns", t.wake_latency_ns),
            ("read_ns", t.read_ns as i64),
            ("estimate_ns", t.estimate_ns as i64),
            ("update_ns", t.update_ns as i64),
            ("control_ns", t.control_ns as i64),
            ("write_ns", t.write_ns as i64),
            ("cycle_period_ns", t.cycle_period_ns as i64),
            ("overruns", t.overruns as i64),
            ("missed_deadlines", t.missed_deadlines as i64),
            ("state_dropped", t.state_dropped as i64),
        ] {
            d.set_item(k, v)?;
        }
        Ok(d.unbind())
    }

    /// Everything, as `hubo read --json` prints it (a dict).
    fn to_dict(&self, py: Python<'_>) -> PyResult<Py<PyAny>> {
        let text = hubo_tools::show::json(&self.f, "", false).to_string();
        Ok(py.import("json")?.call_method1("loads", (text,))?.unbind())
    }

    fn __repr__(&self) -> String {
        format!(
            "<hubo.State cycle {} of a {} robot, t = {:.3} s{}>",
            self.f.header.seq,
            backend_kind::name(self.f.backend),
            self.f.robot_time_ns as f64 * 1e-9,
            if self.estop() { ", e-stop" } else { "" }
        )
    }
}

/// The module: `hubo._hubo` (re-exported by `hubo`).
#[pymodule]
fn _hubo(m: &Bound<'_, PyModule>) -> PyResult<()> {
    let py = m.py();
    m.add_class::<Robot>()?;
    m.add_class::<Pose>()?;
    m.add_class::<State>()?;
    m.add_class::<Lockstep>()?;
    m.add("HuboError", py.get_type::<HuboError>())?;
    m.add("NoDaemon", py.get_type::<NoDaemon>())?;
    m.add("Timeout", py.get_type::<Timeout>())?;
    m.add("Refused", py.get_type::<Refused>())?;
    m.add("TrajectoryFailed", py.get_type::<TrajectoryFailed>())?;
    m.add("JOINT_NAMES", JOINT_NAMES.to_vec())?;
    m.add("FT_NAMES", FT_NAMES.to_vec())?;
    m.add("IMU_NAMES", IMU_NAMES.to_vec())?;
    m.add("NUM_SLOTS", NUM_SLOTS)?;
    Ok(())
}
