//! `hubo pose`

use std::io::IsTerminal;
use std::process::ExitCode;
use std::time::{Duration, Instant};

use anyhow::{Context, Result, bail};
use hubo_ipc::wire::{RefFrame, RefKind, RefMode, StateFrame, joint_flags};
use hubo_ipc::{Instance, JOINT_NAMES};
use hubo_tools::connect::Client;

/// `hubo pose JOINT=RAD... [--mode filter|direct] [--wait [--tolerance R] [--timeout S]]`
#[derive(clap::Args, Debug)]
#[command(
    after_help = "Joint names are Hubo-ACH's (REB, LKN, WST, ...) or OpenHubo's (REP, LKP, TSY, ...), any case.\n\
Values are radians and must be inside the joint's limits (`hubo read --json` shows them).\n\
Example: hubo pose REP=-1.57 LEP=-1.57 --wait"
)]
pub struct Args {
    /// Goals as JOINT=RADIANS.
    #[arg(required = true, value_name = "JOINT=RAD")]
    goals: Vec<String>,
    /// filter: Hubo-ACH's smooth reference filter; direct: straight to the goal (still
    /// velocity-limited).
    #[arg(long, value_enum, default_value_t = Mode::Filter)]
    mode: Mode,
    /// Return only when every joint is within --tolerance of its goal.
    #[arg(long)]
    wait: bool,
    /// Position tolerance for --wait (and over --remote, where a pose streams until reached), rad.
    #[arg(long, default_value_t = 0.01, value_name = "RAD")]
    tolerance: f64,
    /// Give up waiting (or streaming, over --remote) after this long, s.
    #[arg(long, default_value_t = 10.0, value_name = "S", value_parser = hubo_tools::args::seconds(0.0, 86400.0))]
    timeout: f64,
}

#[derive(clap::ValueEnum, Debug, Clone, Copy)]
enum Mode {
    Filter,
    Direct,
}

/// Parses `NAME=VALUE` pairs into (slot, value).
pub fn parse_goals(goals: &[String]) -> Result<Vec<(usize, f64)>> {
    let mut out: Vec<(usize, f64)> = Vec::new();
    for g in goals {
        let (name, value) = g
            .split_once('=')
            .with_context(|| format!("'{g}' is not JOINT=RADIANS (e.g. REP=-1.57)"))?;
        let slot = hubo_ipc::joint_slot(name)?;
        let v: f64 = value
            .trim()
            .parse()
            .with_context(|| format!("{name}: '{value}' is not a number of radians"))?;
        if !v.is_finite() {
            bail!("{name}: {v} is not a finite number of radians");
        }
        if out.iter().any(|(s, _)| *s == slot) {
            bail!("{} is given twice", JOINT_NAMES[slot]);
        }
        out.push((slot, v));
    }
    Ok(out)
}

/// Refuses goals for joints the robot does not drive and goals outside the limits hubod enforces.
pub fn check_limits(goals: &[(usize, f64)], state: &StateFrame) -> Result<()> {
    for &(slot, v) in goals {
        let j = &state.joints[slot];
        if j.flags & joint_flags::ACTIVE == 0 {
            hubo_tools::refuse!(
                "{} is not driven on this robot (hubod's joint table has no limits for it)",
                JOINT_NAMES[slot]
            );
        }
        if v < j.lower || v > j.upper {
            hubo_tools::refuse!(
                "{} = {v} is outside its limits [{}, {}] rad",
                JOINT_NAMES[slot],
                j.lower,
                j.upper
            );
        }
    }
    Ok(())
}

pub fn run(instance: &Instance, args: Args) -> Result<ExitCode> {
    let goals = parse_goals(&args.goals)?;
    if args.wait && !(args.tolerance > 0.0 && args.tolerance.is_finite()) {
        bail!(
            "--tolerance {} must be a positive number of radians",
            args.tolerance
        );
    }
    let client = Client::connect(instance, "pose")?;
    let state = client.current(Duration::from_secs(1))?;
    check_limits(&goals, &state)?;
    let mode = match args.mode {
        Mode::Filter => RefMode::Filter,
        Mode::Direct => RefMode::Direct,
    };
    let mut frame = RefFrame::empty(RefKind::Setpoint);
    for &(slot, v) in &goals {
        frame.set(slot, v, mode);
    }
    let mut sender = client.endpoint.ref_sender()?;
    send_until_taken(&client, &mut sender, &frame, &goals)?;
    if !args.wait {
        return Ok(ExitCode::SUCCESS);
    }
    wait_until_reached(
        &client,
        &goals,
        args.tolerance,
        Duration::from_secs_f64(args.timeout),
    )
}

/// `hubo --remote E pose`: a stream until the joints reach it (see `remote::pose`).
pub fn run_remote(
    instance: &Instance,
    remote: &super::remote::RemoteArgs,
    args: Args,
) -> Result<ExitCode> {
    let goals = parse_goals(&args.goals)?;
    if !(args.tolerance > 0.0 && args.tolerance.is_finite()) {
        bail!(
            "--tolerance {} must be a positive number of radians",
            args.tolerance
        );
    }
    super::remote::pose(
        instance,
        remote,
        &goals,
        matches!(args.mode, Mode::Direct),
        args.tolerance,
        Duration::from_secs_f64(args.timeout),
    )
}

/// Sends the frame and confirms from the state stream that hubod took it (the goals show up);
/// resends a few times in case the publisher was not yet connected.
fn send_until_taken(
    client: &Client,
    sender: &mut hubo_ipc::RefSender,
    frame: &RefFrame,
    goals: &[(usize, f64)],
) -> Result<()> {
    use hubo_ipc::wire::Rejection;
    let mut seq = 0;
    let refused_before = client
        .current(Duration::from_secs(1))?
        .rejected(Rejection::EStopActive);
    for _ in 0..10 {
        sender.send(frame)?;
        let deadline = Instant::now() + Duration::from_millis(200);
        while Instant::now() < deadline {
            let f = client.next(seq, Duration::from_secs(1))?;
            seq = f.header.seq;
            // In e-stop: report it once hubod has seen (and refused) this frame, so that the
            // refusal is on record in its counters and not lost with our publisher.
            if f.daemon_flags & hubo_ipc::wire::daemon_flags::ESTOP != 0
                && (f.rejected(Rejection::EStopActive) > refused_before
                    || Instant::now() >= deadline)
            {
                hubo_tools::refuse!(
                    "hubod is in e-stop and refuses references: `hubo cmd release` first"
                );
            }
            if goals
                .iter()
                .all(|&(s, v)| (f.joints[s].goal - v).abs() < 1e-9)
            {
                return Ok(());
            }
        }
    }
    hubo_tools::refuse!(
        "hubod did not take the reference within 2 s (see `hubo read` for refusals)"
    )
}

fn wait_until_reached(
    client: &Client,
    goals: &[(usize, f64)],
    tol: f64,
    timeout: Duration,
) -> Result<ExitCode> {
    let mut progress = Progress::new("waiting", tol, timeout);
    let mut seq = 0;
    loop {
        let f = client.next(seq, Duration::from_secs(1))?;
        seq = f.header.seq;
        if let Some(code) = progress.check(&f, goals) {
            return Ok(code);
        }
    }
}

/// How far the joints are from a pose, state by state: a line on a terminal, and the verdict
/// once every joint is within the tolerance or the time is up (`hubo pose --wait`, and a remote
/// pose streamed until reached).
pub struct Progress {
    what: &'static str,
    tol: f64,
    timeout: Duration,
    start: Instant,
    tty: bool,
}

impl Progress {
    /// From now; `what` the terminal line says it is doing.
    pub fn new(what: &'static str, tol: f64, timeout: Duration) -> Self {
        Self {
            what,
            tol,
            timeout,
            start: Instant::now(),
            tty: std::io::stderr().is_terminal(),
        }
    }

    /// Whether the time is up.
    pub fn timed_out(&self) -> bool {
        self.start.elapsed() >= self.timeout
    }

    /// `Some(exit code)` when done: success within the tolerance, 1 after the timeout (each far
    /// joint listed on stderr).
    pub fn check(&mut self, f: &StateFrame, goals: &[(usize, f64)]) -> Option<ExitCode> {
        let errors: Vec<(usize, f64)> = goals
            .iter()
            .map(|&(s, v)| (s, f.joints[s].position - v))
            .collect();
        let worst = errors.iter().map(|(_, e)| e.abs()).fold(0.0, f64::max);
        if self.tty {
            eprint!(
                "\r{}: largest error {worst:.4} rad, {:.1} s   ",
                self.what,
                self.start.elapsed().as_secs_f64()
            );
        }
        let reached = worst <= self.tol;
        if !reached && !self.timed_out() {
            return None;
        }
        if self.tty {
            eprintln!();
        }
        if reached {
            return Some(ExitCode::SUCCESS);
        }
        eprintln!(
            "hubo pose: joints not within {} rad after {:.1} s:",
            self.tol,
            self.timeout.as_secs_f64()
        );
        for (s, e) in errors.iter().filter(|(_, e)| e.abs() > self.tol) {
            let j = &f.joints[*s];
            eprintln!(
                "  {}: position {:.4}, goal {:.4}, error {:+.4} rad",
                JOINT_NAMES[*s], j.position, j.goal, e
            );
        }
        Some(ExitCode::from(1))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn s(v: &[&str]) -> Vec<String> {
        v.iter().map(|x| x.to_string()).collect()
    }

    #[test]
    fn parses_aliases_and_negative_values() {
        let g = parse_goals(&s(&["REP=-1.57", "lkn=0.5"])).unwrap();
        assert_eq!(g, vec![(14, -1.57), (22, 0.5)]);
    }

    #[test]
    fn typos_suggest_close_names() {
        let e = parse_goals(&s(&["RBE=1"])).unwrap_err().to_string();
        assert!(
            e.contains("'RBE' is not a joint name (did you mean") && e.contains("REB"),
            "{e}"
        );
        assert!(parse_goals(&s(&["REB"])).is_err());
        assert!(
            parse_goals(&s(&["REB=abc"]))
                .unwrap_err()
                .to_string()
                .contains("not a number")
        );
        assert!(parse_goals(&s(&["REB=nan"])).is_err());
        assert!(
            parse_goals(&s(&["REB=1", "rep=2"]))
                .unwrap_err()
                .to_string()
                .contains("twice")
        );
    }

    #[test]
    fn limits_are_checked_against_the_daemons() {
        let mut f = StateFrame::zeroed();
        f.joints[14].flags = joint_flags::ACTIVE;
        f.joints[14].lower = -2.66;
        f.joints[14].upper = 0.35;
        assert!(check_limits(&[(14, -1.0)], &f).is_ok());
        let e = check_limits(&[(14, -3.0)], &f).unwrap_err().to_string();
        assert_eq!(e, "REB = -3 is outside its limits [-2.66, 0.35] rad");
        assert!(
            check_limits(&[(34, 0.1)], &f)
                .unwrap_err()
                .to_string()
                .contains("not driven")
        );
    }
}
