//! `hubo-vboards`: every JMC, FT, IMU and power board of a CAN table, answering on real CAN
//! interfaces (vcan in tests) as the boards would — so that the `can` backend is tested exactly
//! as it runs on the robot. Faults on command-line flags or from a timed fault file; a person's
//! push on a joint (`push LSP 10`, N·m) on the control file, which a compliant joint yields to.

use std::path::PathBuf;
use std::time::{Duration, Instant};

use anyhow::{Context, Result, bail};
use clap::Parser;
use hubo_drivers::can::CanTable;
use hubo_drivers::can::bus::{
    CanBus, ERROR_BUS_OFF, ERROR_PROTOCOL, ERROR_RESTARTED, Received, wait_readable,
};
use hubo_drivers::can::vboards::{Fault, Reply, VirtualBoards};

/// Virtual Hubo boards on CAN.
#[derive(Parser, Debug)]
#[command(
    version,
    after_help = "Examples:\n  hubo-vboards --bus vcan0,vcan1\n  hubo-vboards --bus vcan0,vcan1 --silent JMC3 --stuck RKN\n  hubo-vboards --bus vcan0,vcan1 --faults faults.txt\n\n\
Fault file lines: `TIME_S silent BOARD`, `TIME_S answer BOARD`, `TIME_S late BOARD MS`,\n`TIME_S stuck JOINT`, `TIME_S unstuck JOINT`, `TIME_S garbage BOARD` (wrong-length replies),\n`TIME_S clean BOARD` (times from start; # comments),\n`TIME_S error BUS` (an error frame on bus 0 or 1), `TIME_S busoff BUS MS` (a bus-off error frame;\nthe bus's boards stay silent for MS, then a restarted error frame).\nControl file: the same lines without the time, appended while it runs (echo \"silent JMC3\" >> FILE)."
)]
struct Args {
    /// Joint table: drchubo, huboplus, or a CAN table file.
    #[arg(long, default_value = "drchubo")]
    table: String,
    /// Interfaces of bus 0 and bus 1.
    #[arg(long, default_value = "vcan0,vcan1", value_delimiter = ',')]
    bus: Vec<String>,
    /// Start unhomed with control off (as after power-up); default: homed, control on.
    #[arg(long)]
    unhomed: bool,
    /// Boards that never answer (by name, e.g. JMC3).
    #[arg(long, value_name = "BOARD")]
    silent: Vec<String>,
    /// Joints whose encoder is stuck (Hubo-ACH names).
    #[arg(long, value_name = "JOINT")]
    stuck: Vec<String>,
    /// A joint whose board reports firmware limits other than the joint table's, rad (e.g.
    /// `LKN=-0.77:2.71`; default: the shipped joint table's).
    #[arg(long, value_name = "JOINT=LOWER:UPPER")]
    firmware_limit: Vec<String>,
    /// Timed faults, one per line.
    #[arg(long, value_name = "FILE")]
    faults: Option<PathBuf>,
    /// Faults on command: lines appended to this file (`silent JMC3`, no time) take effect at once.
    #[arg(long, value_name = "FILE")]
    control: Option<PathBuf>,
    /// Stop after this long, s (default: run until killed).
    #[arg(long)]
    duration: Option<f64>,
}

fn board_number(table: &CanTable, name: &str) -> Result<u8> {
    table
        .boards
        .iter()
        .find(|b| b.name.eq_ignore_ascii_case(name))
        .map(|b| b.number)
        .with_context(|| format!("no board '{name}' in the {} table", table.variant))
}

/// What a fault line asks for.
#[derive(Debug, Clone, Copy)]
enum Action {
    /// A change to the boards' behaviour.
    Fault(Fault),
    /// One error frame on a bus.
    ErrorFrame { bus: usize },
    /// A bus-off error frame; the bus's boards silent for `s`, then restarted.
    BusOff { bus: usize, s: f64 },
}

fn millis(w: &[&str]) -> Result<f64> {
    let ms: f64 = w
        .get(2)
        .context("missing time, ms")?
        .parse()
        .context("ms is not a number")?;
    if !(0.0..=10_000.0).contains(&ms) {
        bail!("{ms} ms must be 0-10000");
    }
    Ok(ms)
}

/// Parses `FAULT ARG [MS]` (a fault line without its time).
fn fault_words(table: &CanTable, w: &[&str]) -> Result<Action> {
    let arg = w.get(1).context("missing board, joint or bus")?;
    let bus = || -> Result<usize> {
        match *arg {
            "0" => Ok(0),
            "1" => Ok(1),
            other => bail!("bus '{other}' must be 0 or 1"),
        }
    };
    Ok(Action::Fault(
        match *w.first().context("missing fault")? {
            "error" => return Ok(Action::ErrorFrame { bus: bus()? }),
            "busoff" => {
                return Ok(Action::BusOff {
                    bus: bus()?,
                    s: millis(w)? / 1000.0,
                });
            }
            "silent" => Fault::Silent {
                board: board_number(table, arg)?,
                on: true,
            },
            "answer" => Fault::Silent {
                board: board_number(table, arg)?,
                on: false,
            },
            "late" => Fault::Late {
                board: board_number(table, arg)?,
                delay_s: millis(w)? / 1000.0,
            },
            "stuck" => Fault::Stuck {
                slot: hubo_ipc::joint_slot(arg)?,
                on: true,
            },
            "unstuck" => Fault::Stuck {
                slot: hubo_ipc::joint_slot(arg)?,
                on: false,
            },
            "push" => {
                let nm: f64 = w
                    .get(2)
                    .context("missing torque, N·m")?
                    .parse()
                    .context("torque is not a number")?;
                if !(nm.is_finite() && nm.abs() <= 100.0) {
                    bail!("{nm} N·m must be within ±100");
                }
                Fault::Push {
                    slot: hubo_ipc::joint_slot(arg)?,
                    torque_nm: nm,
                }
            }
            "garbage" => Fault::Garbage {
                board: board_number(table, arg)?,
                on: true,
            },
            "clean" => Fault::Garbage {
                board: board_number(table, arg)?,
                on: false,
            },
            other => bail!(
                "unknown fault '{other}' (silent, answer, late, stuck, unstuck, garbage, clean, error, busoff, push)"
            ),
        },
    ))
}

/// Parses a fault file into (time, fault), sorted by time; errors name the line.
fn fault_file(table: &CanTable, path: &PathBuf) -> Result<Vec<(f64, Action)>> {
    let text =
        std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
    let mut out = Vec::new();
    for (n, line) in text.lines().enumerate() {
        let line = line.split('#').next().unwrap_or("").trim();
        if line.is_empty() {
            continue;
        }
        let at = |e: anyhow::Error| e.context(format!("{}:{}: `{line}`", path.display(), n + 1));
        let w: Vec<&str> = line.split_whitespace().collect();
        let parse = || -> Result<(f64, Action)> {
            let t: f64 = w
                .first()
                .context("missing time")?
                .parse()
                .context("time is not a number")?;
            if !(t.is_finite() && t >= 0.0) {
                bail!("time {t} must be ≥ 0");
            }
            Ok((t, fault_words(table, &w[1..])?))
        };
        out.push(parse().map_err(at)?);
    }
    out.sort_by(|a, b| a.0.total_cmp(&b.0));
    Ok(out)
}

fn main() -> std::process::ExitCode {
    match run(Args::parse()) {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("hubo-vboards: {e:#}");
            std::process::ExitCode::from(2)
        }
    }
}

fn run(args: Args) -> Result<()> {
    let table = match CanTable::builtin(&args.table) {
        Some(t) => t,
        None => CanTable::load(std::path::Path::new(&args.table))?,
    };
    if args.bus.len() != 2 {
        bail!(
            "--bus takes two interfaces (bus 0, bus 1), got {}",
            args.bus.len()
        );
    }
    // A bus that fails (interface down) is reopened every 100 ms, like the driver does.
    let mut buses = [
        Some(CanBus::open(&args.bus[0])?),
        Some(CanBus::open(&args.bus[1])?),
    ];
    let mut reopen_at = [0.0f64; 2];
    let mut down = [false; 2]; // logged once per outage
    let mut timed = match &args.faults {
        Some(p) => fault_file(&table, p)?,
        None => Vec::new(),
    };
    timed.reverse(); // pop from the end, earliest first
    let mut boards = VirtualBoards::new(table.clone(), !args.unhomed);
    for b in &args.silent {
        boards.inject(Fault::Silent {
            board: board_number(&table, b)?,
            on: true,
        });
    }
    for j in &args.stuck {
        boards.inject(Fault::Stuck {
            slot: hubo_ipc::joint_slot(j)?,
            on: true,
        });
    }
    for spec in &args.firmware_limit {
        let bad = || anyhow::anyhow!("--firmware-limit {spec}: must be JOINT=LOWER:UPPER in rad");
        let (name, range) = spec.split_once('=').ok_or_else(bad)?;
        let (lo, hi) = range.split_once(':').ok_or_else(bad)?;
        let (lo, hi): (f64, f64) = (
            lo.parse().map_err(|_| bad())?,
            hi.parse().map_err(|_| bad())?,
        );
        if !(lo.is_finite() && hi.is_finite() && lo < hi) {
            return Err(bad());
        }
        let slot = hubo_ipc::joint_slot(name)?;
        let index = table
            .joints
            .iter()
            .position(|j| j.slot == slot && j.active)
            .with_context(|| {
                format!(
                    "--firmware-limit: {name} is not an active joint of {}",
                    table.variant
                )
            })?;
        let j = table.joints[index];
        let counts = |rad: f64| (j.dir * rad * j.scale.counts_per_rad()).round() as i32;
        let (a, b) = (counts(lo), counts(hi));
        boards.params[index].lower_limit = a.min(b);
        boards.params[index].upper_limit = a.max(b);
    }
    eprintln!(
        "hubo-vboards: {} boards, {} sensors of {} on {} / {}",
        table.boards.len(),
        table.sensors.len(),
        table.variant,
        args.bus[0],
        args.bus[1]
    );

    // The control file: read what was appended since last time, every 20 ms.
    let mut control_read = 0usize;
    let mut control_next = 0.0;
    let start = Instant::now();
    let mut last = 0.0;
    let mut pending: Vec<Reply> = Vec::new();
    let mut replies = Vec::new();
    let mut restart_at: [Option<f64>; 2] = [None, None];
    let error_frame = |buses: &[Option<CanBus>; 2], bus: usize, bits: u32| {
        if let Some(b) = &buses[bus]
            && let Err(e) = b.send_error(bits)
        {
            eprintln!("hubo-vboards: sending an error frame: {e}");
        }
    };
    let act = |a: Action,
               now: f64,
               boards: &mut VirtualBoards,
               buses: &[Option<CanBus>; 2],
               restart_at: &mut [Option<f64>; 2]| match a {
        Action::Fault(f) => boards.inject(f),
        Action::ErrorFrame { bus } => error_frame(buses, bus, ERROR_PROTOCOL),
        Action::BusOff { bus, s } => {
            error_frame(buses, bus, ERROR_BUS_OFF);
            boards.inject(Fault::BusOff {
                bus: bus as u8,
                on: true,
            });
            restart_at[bus] = Some(now + s);
        }
    };
    loop {
        let now = start.elapsed().as_secs_f64();
        if args.duration.is_some_and(|d| now >= d) {
            return Ok(());
        }
        while timed.last().is_some_and(|(t, _)| *t <= now) {
            let (_, a) = timed.pop().expect("checked");
            eprintln!("hubo-vboards: {now:.3} s: {a:?}");
            act(a, now, &mut boards, &buses, &mut restart_at);
        }
        for bus in 0..2 {
            if restart_at[bus].is_some_and(|t| now >= t) {
                restart_at[bus] = None;
                boards.inject(Fault::BusOff {
                    bus: bus as u8,
                    on: false,
                });
                error_frame(&buses, bus, ERROR_RESTARTED);
                eprintln!("hubo-vboards: {now:.3} s: bus {bus} restarted");
            }
        }
        if let Some(path) = &args.control
            && now >= control_next
        {
            control_next = now + 0.02;
            let text = std::fs::read_to_string(path).unwrap_or_default();
            if text.len() > control_read {
                // Only whole lines: a writer may be mid-line.
                let end = text[control_read..]
                    .rfind('\n')
                    .map_or(control_read, |i| control_read + i + 1);
                for line in text[control_read..end].lines() {
                    let w: Vec<&str> = line
                        .split('#')
                        .next()
                        .unwrap_or("")
                        .split_whitespace()
                        .collect();
                    if w.is_empty() {
                        continue;
                    }
                    match fault_words(&table, &w) {
                        Ok(a) => {
                            eprintln!("hubo-vboards: {now:.3} s: {a:?} (on command)");
                            act(a, now, &mut boards, &buses, &mut restart_at);
                        }
                        Err(e) => eprintln!("hubo-vboards: control line `{line}`: {e:#}"),
                    }
                }
                control_read = end;
            }
        }
        boards.step(now - last, now);
        last = now;
        for i in 0..2 {
            if buses[i].is_none() && now >= reopen_at[i] {
                buses[i] = CanBus::open(&args.bus[i]).ok();
                reopen_at[i] = now + 0.1;
            }
        }
        // Sleep until a frame comes, a late reply is due, or 1 ms passes (the servo's step).
        let due = pending.iter().map(|r| r.at).fold(f64::INFINITY, f64::min);
        let wait = Duration::from_secs_f64((due - now).clamp(0.0, 0.001));
        let ready = if buses.iter().all(Option::is_none) {
            std::thread::sleep(wait);
            [false; 2]
        } else {
            wait_readable([buses[0].as_ref(), buses[1].as_ref()], wait).unwrap_or([true; 2])
        };
        for (i, _) in ready.iter().enumerate().filter(|(_, r)| **r) {
            while let Some(bus) = &buses[i] {
                match bus.try_recv() {
                    Ok(Some(Received::Frame(f))) => {
                        if down[i] {
                            down[i] = false;
                            eprintln!("hubo-vboards: {} is back", args.bus[i]);
                        }
                        boards.handle(i as u8, &f, start.elapsed().as_secs_f64(), &mut replies);
                        pending.append(&mut replies);
                    }
                    Ok(Some(_)) => {}
                    Ok(None) => break,
                    Err(e) => {
                        if !down[i] {
                            down[i] = true;
                            eprintln!("hubo-vboards: {e}; reopening every 100 ms");
                        }
                        buses[i] = None;
                        reopen_at[i] = now + 0.1;
                    }
                }
            }
        }
        let now = start.elapsed().as_secs_f64();
        pending.retain(|r| {
            if r.at > now {
                return true;
            }
            let i = usize::from(r.bus);
            if let Some(bus) = &buses[i]
                && let Err(e) = bus.send(&r.frame)
                && !down[i]
            {
                // Once per outage: a line per lost reply would slow the emulator down.
                down[i] = true;
                eprintln!("hubo-vboards: send failed: {e}; replies on this bus are dropped until it works again");
            }
            false
        });
    }
}
