//! `hubo board`: the CAN boards' own parameters (Hubo-ACH's start-up read and
//! `hubo-homeparams`): show them, and write firmware limits and home parameters.

use std::io::{BufRead, IsTerminal, Write};
use std::process::ExitCode;
use std::time::Duration;

use anyhow::{Context, Result, bail};
use hubo_ipc::wire::{
    BOARD_PARAM_NAMES, BoardParamsEntry, BoardParamsFrame, CommandCode, CommandRequest, StateFrame,
    backend_kind, board_param,
};
use hubo_ipc::{Instance, JOINT_NAMES};
use serde_json::{Value, json};

use super::cmd::Session;

/// `hubo board params|set-limits|set-home`
#[derive(clap::Args, Debug)]
#[command(
    after_help = "The boards' parameters are read by hubod's can backend at start (frames A-I of every joint,\n\
unless hubod ran with --skip-board-params) and published on <instance>/board_params.\n\
set-limits and set-home show what they would write and write it only with --write, after you\n\
type 'yes' (or with --yes). The board keeps what it is sent; hubod reads it back at its next start.\n\
Examples: hubo board params; hubo board params RKN --json;\n\
hubo board set-limits RSP --lower -2.0 --upper 2.0 --write"
)]
pub struct Args {
    #[command(subcommand)]
    what: What,
}

#[derive(clap::Subcommand, Debug)]
enum What {
    /// Show the parameters of a joint's board channel (every field), or of all joints (a table):
    /// encoder resolution, motor direction, firmware limits beside hubod's, home parameters, max
    /// velocity, acceleration and PWM, jam and saturation settings.
    Params {
        /// A joint (Hubo-ACH name) or `all`.
        #[arg(default_value = "all")]
        joint: String,
        /// JSON instead of text.
        #[arg(long)]
        json: bool,
    },
    /// Write a joint's firmware position limits, rad (Hubo-ACH's `hubo-homeparams -l`). hubod
    /// refuses them in e-stop and when the joint is outside them.
    SetLimits {
        /// The joint (Hubo-ACH name).
        joint: String,
        /// Lower limit, rad.
        #[arg(long, value_name = "RAD", allow_negative_numbers = true)]
        lower: f64,
        /// Upper limit, rad.
        #[arg(long, value_name = "RAD", allow_negative_numbers = true)]
        upper: f64,
        #[command(flatten)]
        write: Write_,
    },
    /// Write a joint's home parameters: offset (rad), search direction and limit (the
    /// firmware's bytes; by default the ones its board reported). hubod refuses them in e-stop
    /// and while the joint is under position control.
    SetHome {
        /// The joint (Hubo-ACH name).
        joint: String,
        /// Home offset, rad.
        #[arg(long, value_name = "RAD", allow_negative_numbers = true)]
        offset: f64,
        /// Search direction (0 or 1) [default: the board's].
        #[arg(long, value_name = "0|1")]
        search_direction: Option<u8>,
        /// Search limit (0-255) [default: the board's].
        #[arg(long, value_name = "N")]
        search_limit: Option<u16>,
        #[command(flatten)]
        write: Write_,
    },
}

/// What makes a set-* command write.
#[derive(clap::Args, Debug, Clone, Copy)]
struct Write_ {
    /// Write it to the board (without: show what would be written, and stop).
    #[arg(long)]
    write: bool,
    /// Do not ask for confirmation (for scripts).
    #[arg(long, requires = "write")]
    yes: bool,
    /// How long to wait for hubod's reply, s.
    #[arg(long, default_value_t = 2.0, value_name = "S", value_parser = hubo_tools::args::seconds(0.01, 60.0))]
    timeout: f64,
}

pub fn run(instance: &Instance, args: Args) -> Result<ExitCode> {
    let (state, params) = fetch(instance)?;
    match args.what {
        What::Params { joint, json } => {
            let slots = pick(&params, &joint)?;
            if json {
                println!("{}", to_json(&params, &state, &slots, instance.name()));
            } else if joint.eq_ignore_ascii_case("all") {
                print!("{}", table(&params, &state, &slots));
            } else {
                print!("{}", fields(&params.joints[slots[0]], &state, slots[0]));
            }
            Ok(ExitCode::SUCCESS)
        }
        What::SetLimits {
            joint,
            lower,
            upper,
            write,
        } => {
            let slot = one(&params, &joint)?;
            let e = &params.joints[slot];
            let j = &state.joints[slot];
            let mut plan = format!(
                "{}: firmware limits {} -> {lower:.4}…{upper:.4} rad (hubod's {:.4}…{:.4})",
                JOINT_NAMES[slot],
                now_limits(e),
                j.lower,
                j.upper
            );
            if lower < j.lower - 1e-3 || upper > j.upper + 1e-3 {
                plan.push_str(
                    "\n  wider than hubod's joint table: hubod's still apply first; the firmware's are the last line",
                );
            }
            let mut req = CommandRequest::new(0, CommandCode::SetLimits, slot as i32);
            req.args[..2].copy_from_slice(&[lower, upper]);
            confirm_and_send(instance, &plan, req, write)
        }
        What::SetHome {
            joint,
            offset,
            search_direction,
            search_limit,
            write,
        } => {
            let slot = one(&params, &joint)?;
            let e = &params.joints[slot];
            let board = |i: usize, what: &str| -> Result<f64> {
                if e.read == 0 {
                    bail!(
                        "{}: its board's parameters were not read, so its {what} is unknown: give --{}",
                        JOINT_NAMES[slot],
                        what.replace(' ', "-")
                    );
                }
                Ok(f64::from(e.values[i]))
            };
            let direction = match search_direction {
                Some(d) => f64::from(d),
                None => board(board_param::SEARCH_DIRECTION, "search direction")?,
            };
            let limit = match search_limit {
                Some(l) => f64::from(l),
                None => board(board_param::SEARCH_LIMIT, "search limit")?,
            };
            let now = if e.read != 0 || e.written != 0 {
                format!(
                    "{:.4} rad (search direction {}, limit {})",
                    e.home_offset_rad,
                    e.values[board_param::SEARCH_DIRECTION],
                    e.values[board_param::SEARCH_LIMIT]
                )
            } else {
                "unknown (not read)".into()
            };
            let plan = format!(
                "{}: home offset {now} -> {offset:.4} rad (search direction {direction}, limit {limit})",
                JOINT_NAMES[slot]
            );
            let mut req = CommandRequest::new(0, CommandCode::SetHome, slot as i32);
            req.args[..3].copy_from_slice(&[offset, direction, limit]);
            confirm_and_send(instance, &plan, req, write)
        }
    }
}

/// hubod's state (for its backend and joint limits) and its board parameters.
fn fetch(instance: &Instance) -> Result<(StateFrame, BoardParamsFrame)> {
    let client = hubo_tools::connect::Client::connect(instance, "board")?;
    let state = client.current(Duration::from_secs(1))?;
    if state.backend != backend_kind::CAN {
        bail!(
            "hubod on instance '{}' runs the {} backend: board parameters exist only on the can backend",
            instance.name(),
            backend_kind::name(state.backend)
        );
    }
    let reader = client.endpoint.board_params_reader()?;
    let Some(params) = reader.history(Duration::from_secs(1))? else {
        bail!(
            "hubod on instance '{}' published no board parameters within 1 s",
            instance.name()
        );
    };
    if params.header.stamp_ns != state.started_ns {
        bail!("the board parameters are of another hubod run than the state; try again");
    }
    Ok((state, params))
}

/// The slots `joint` names (`all`: every joint the robot has).
fn pick(params: &BoardParamsFrame, joint: &str) -> Result<Vec<usize>> {
    if joint.eq_ignore_ascii_case("all") {
        return Ok((0..params.joints.len())
            .filter(|s| params.joints[*s].present != 0)
            .collect());
    }
    Ok(vec![one(params, joint)?])
}

/// The slot of one joint the robot has on a board with parameters.
fn one(params: &BoardParamsFrame, joint: &str) -> Result<usize> {
    let slot = hubo_ipc::joint_slot(joint)?;
    if params.joints[slot].present == 0 {
        bail!(
            "joint {}: not a joint with board parameters on this robot (not active in its CAN table, or the power board)",
            JOINT_NAMES[slot]
        );
    }
    Ok(slot)
}

fn now_limits(e: &BoardParamsEntry) -> String {
    if e.read != 0 || e.written != 0 {
        format!("{:.4}…{:.4}", e.lower_rad, e.upper_rad)
    } else {
        "unknown (not read)".into()
    }
}

/// Whether the firmware's limits let the joint further than hubod's joint table does.
fn wider(e: &BoardParamsEntry, state: &StateFrame, slot: usize) -> bool {
    let j = &state.joints[slot];
    e.lower_rad < j.lower - 1e-3 || e.upper_rad > j.upper + 1e-3
}

fn origin(e: &BoardParamsEntry) -> &'static str {
    match (e.read != 0, e.written != 0) {
        (_, true) => "written by hubod since its start (not read back)",
        (true, false) => "read from the board at hubod's start",
        (false, false) => "not read (no reply within can.board_param_timeout_s)",
    }
}

/// A table of every picked joint (text).
fn table(params: &BoardParamsFrame, state: &StateFrame, slots: &[usize]) -> String {
    let mut out = String::new();
    if params.asked == 0 {
        out.push_str("hubod was started with --skip-board-params: nothing was read\n");
    }
    out.push_str(&format!(
        "{:<5} {:>5} {:>3} {:>6} {:>3} {:>19} {:>17} {:>9} {:>6} {:>6} {:>4} {:>6} {:>6}\n",
        "joint",
        "board",
        "ch",
        "enc",
        "dir",
        "firmware lim (rad)",
        "hubod's (rad)",
        "home rad",
        "maxvel",
        "maxacc",
        "pwm",
        "jam s",
        "sat s"
    ));
    for &s in slots {
        let e = &params.joints[s];
        let j = &state.joints[s];
        let v = |name: &str| e.values[index(name)];
        let row = if e.read == 0 && e.written == 0 {
            format!("{:>8}  not read", "")
        } else {
            format!(
                "{:>6} {:>3} {:>19} {:>17} {:>9.4} {:>6} {:>6} {:>4} {:>6.1} {:>6.1}{}",
                v("encoder_resolution"),
                v("motor_direction"),
                format!("{:.3}…{:.3}", e.lower_rad, e.upper_rad),
                format!("{:.3}…{:.3}", j.lower, j.upper),
                e.home_offset_rad,
                v("max_vel"),
                v("max_acc"),
                v("max_pwm"),
                f64::from(v("jam_time")) * 0.1,
                f64::from(v("pwm_saturation_time")) * 0.1,
                match (wider(e, state, s), e.written != 0) {
                    (true, _) => "  WIDER than hubod's",
                    (false, true) => "  (written, not read back)",
                    _ => "",
                }
            )
        };
        out.push_str(&format!(
            "{:<5} {:>5} {:>3} {row}\n",
            JOINT_NAMES[s],
            format!("{:#04x}", e.board),
            e.channel
        ));
    }
    out
}

/// Every field of one joint (text).
fn fields(e: &BoardParamsEntry, state: &StateFrame, slot: usize) -> String {
    let j = &state.joints[slot];
    let mut out = format!(
        "{}: board {:#04x} channel {}: {}\n",
        JOINT_NAMES[slot],
        e.board,
        e.channel,
        origin(e)
    );
    if e.read == 0 && e.written == 0 {
        return out;
    }
    out.push_str(&format!(
        "  firmware limits  {:.4} … {:.4} rad   (hubod's {:.4} … {:.4}){}\n  home offset      {:.4} rad\n",
        e.lower_rad,
        e.upper_rad,
        j.lower,
        j.upper,
        if wider(e, state, slot) {
            "  WIDER than hubod's"
        } else {
            ""
        },
        e.home_offset_rad
    ));
    for (name, v) in BOARD_PARAM_NAMES.iter().zip(e.values) {
        out.push_str(&format!("  {name:<21} {v}\n"));
    }
    out
}

fn index(name: &str) -> usize {
    BOARD_PARAM_NAMES
        .iter()
        .position(|n| *n == name)
        .expect("a name of BOARD_PARAM_NAMES")
}

fn to_json(
    params: &BoardParamsFrame,
    state: &StateFrame,
    slots: &[usize],
    instance: &str,
) -> Value {
    let joints: Vec<Value> = slots
        .iter()
        .map(|&s| {
            let e = &params.joints[s];
            let j = &state.joints[s];
            let values: serde_json::Map<String, Value> = BOARD_PARAM_NAMES
                .iter()
                .zip(e.values)
                .map(|(n, v)| ((*n).to_owned(), json!(v)))
                .collect();
            let known = e.read != 0 || e.written != 0;
            json!({
                "joint": JOINT_NAMES[s],
                "board": e.board,
                "channel": e.channel,
                "read": e.read != 0,
                "written": e.written != 0,
                "lower_rad": known.then_some(e.lower_rad),
                "upper_rad": known.then_some(e.upper_rad),
                "home_offset_rad": known.then_some(e.home_offset_rad),
                "hubod_lower_rad": j.lower,
                "hubod_upper_rad": j.upper,
                "wider_than_hubod": known && wider(e, state, s),
                "params": known.then_some(Value::Object(values)),
            })
        })
        .collect();
    json!({
        "instance": instance,
        "asked": params.asked != 0,
        "joints": joints,
    })
}

/// Shows `plan`; with `--write`, asks (unless `--yes`) and sends `req`.
fn confirm_and_send(
    instance: &Instance,
    plan: &str,
    req: CommandRequest,
    write: Write_,
) -> Result<ExitCode> {
    println!("{plan}");
    if !write.write {
        println!("dry run: nothing written (add --write to write it to the board)");
        return Ok(ExitCode::SUCCESS);
    }
    if !write.yes {
        let stdin = std::io::stdin();
        if !stdin.is_terminal() {
            bail!(
                "not writing without a confirmation: standard input is not a terminal (add --yes)"
            );
        }
        print!("Write this to the board? Type 'yes': ");
        std::io::stdout().flush()?;
        let mut answer = String::new();
        stdin
            .lock()
            .read_line(&mut answer)
            .context("reading the answer")?;
        if answer.trim() != "yes" {
            println!("not written");
            return Ok(ExitCode::from(1));
        }
    }
    let mut session = Session::new(instance);
    let (ok, text) = session.send(req, Duration::from_secs_f64(write.timeout))?;
    println!("{text}");
    if ok {
        println!(
            "`hubo board params` shows what was sent; the board's values are read back at hubod's next start"
        );
    }
    Ok(if ok {
        ExitCode::SUCCESS
    } else {
        ExitCode::from(1)
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn frames() -> (BoardParamsFrame, StateFrame) {
        let mut p = BoardParamsFrame::zeroed();
        p.asked = 1;
        let rsp = hubo_ipc::joint_slot("RSP").unwrap();
        let e = &mut p.joints[rsp];
        e.present = 1;
        e.read = 1;
        e.board = 0x08;
        e.lower_rad = -3.0;
        e.upper_rad = 1.0;
        e.values[index("encoder_resolution")] = 4000;
        let rkn = hubo_ipc::joint_slot("RKN").unwrap();
        p.joints[rkn].present = 1;
        let mut s = StateFrame::zeroed();
        s.joints[rsp].lower = -2.0;
        s.joints[rsp].upper = 2.0;
        (p, s)
    }

    #[test]
    fn a_firmware_limit_wider_than_hubods_is_marked_and_an_unread_joint_says_so() {
        let (p, s) = frames();
        let slots = pick(&p, "all").unwrap();
        assert_eq!(slots.len(), 2);
        let t = table(&p, &s, &slots);
        assert!(t.contains("WIDER"), "{t}");
        assert!(t.contains("RKN") && t.contains("not read"), "{t}");
        let j = to_json(&p, &s, &slots, "hubo");
        assert_eq!(j["joints"][0]["wider_than_hubod"], true);
        assert_eq!(j["joints"][0]["params"]["encoder_resolution"], 4000);
        assert_eq!(j["joints"][1]["params"], Value::Null);
        let rsp = hubo_ipc::joint_slot("RSP").unwrap();
        assert!(fields(&p.joints[rsp], &s, rsp).contains("encoder_resolution    4000"));
    }

    #[test]
    fn a_joint_the_robot_lacks_or_an_unknown_name_is_refused_by_name() {
        let (p, _) = frames();
        let e = one(&p, "LEB").unwrap_err().to_string();
        assert!(
            e.contains("LEB") && e.contains("not a joint with board parameters"),
            "{e}"
        );
        assert!(one(&p, "XYZ").is_err());
    }
}
