//! `hubo console`: Hubo-ACH's console, interactive — the `hubo cmd` commands one per line, with
//! history (`~/.hubo_history`) and completion of commands, joint and sensor names. Reads plain
//! lines when stdin is not a terminal, so scripts can pipe commands in.

use std::io::{BufRead, IsTerminal};
use std::process::ExitCode;
use std::time::Duration;

use anyhow::Result;
use clap::Parser;
use hubo_ipc::Instance;
use rustyline::completion::{Completer, Pair};
use rustyline::highlight::Highlighter;
use rustyline::hint::Hinter;
use rustyline::history::DefaultHistory;
use rustyline::validate::Validator;
use rustyline::{Context, Editor, Helper};

use super::cmd::{Session, What};

/// `hubo console`
#[derive(clap::Args, Debug)]
#[command(
    after_help = "Commands: estop, release, home J|all, ctrl J|all on|off, zero J, null-ft S|all, null-imu,\nnull-tilt T|all, init J|all, fet J on|off, beep J [--seconds S], alarm J 1-4|off,\ngains J --kp --ki --kd [--current], comply J on|off, status J|all; help; quit. Tab completes\nnames.\nExample: printf 'status all\\nhome RKN\\n' | hubo console"
)]
pub struct Args {
    /// How long to wait for each reply, s.
    #[arg(long, default_value_t = 2.0, value_name = "S", value_parser = hubo_tools::args::seconds(0.01, 60.0))]
    timeout: f64,
}

/// One console line, parsed as `hubo cmd` parses its arguments.
#[derive(Parser, Debug)]
#[command(name = "", no_binary_name = true, disable_help_flag = true)]
struct Line {
    #[command(subcommand)]
    what: What,
}

const WORDS: [&str; 19] = [
    "estop",
    "release",
    "home",
    "ctrl",
    "zero",
    "null-ft",
    "null-imu",
    "null-tilt",
    "init",
    "fet",
    "beep",
    "alarm",
    "gains",
    "comply",
    "status",
    "help",
    "quit",
    "on",
    "off",
];

/// Completes the word under the cursor: a command first, then joint names, sensors, all, on/off.
struct Names;

impl Completer for Names {
    type Candidate = Pair;

    fn complete(
        &self,
        line: &str,
        pos: usize,
        _: &Context<'_>,
    ) -> rustyline::Result<(usize, Vec<Pair>)> {
        let start = line[..pos].rfind(char::is_whitespace).map_or(0, |i| i + 1);
        let word = &line[start..pos];
        let first = line[..start].trim().is_empty();
        let mut pool: Vec<&str> = Vec::new();
        if first {
            pool.extend(WORDS.iter().take(12));
        } else {
            pool.extend(
                hubo_ipc::JOINT_NAMES
                    .iter()
                    .filter(|n| !n.starts_with("unused")),
            );
            pool.extend(hubo_ipc::wire::FT_NAMES);
            pool.extend(["all", "on", "off"]);
        }
        let hits = pool
            .into_iter()
            .filter(|c| {
                c.to_ascii_lowercase()
                    .starts_with(&word.to_ascii_lowercase())
            })
            .map(|c| Pair {
                display: c.to_owned(),
                replacement: c.to_owned(),
            })
            .collect();
        Ok((start, hits))
    }
}

impl Hinter for Names {
    type Hint = String;
}
impl Highlighter for Names {}
impl Validator for Names {}
impl Helper for Names {}

pub fn run(instance: &Instance, args: Args) -> Result<ExitCode> {
    let timeout = Duration::from_secs_f64(args.timeout);
    let mut session = Session::new(instance);
    let mut refused = 0;
    if !std::io::stdin().is_terminal() {
        for line in std::io::stdin().lock().lines() {
            match one(&mut session, &line?, timeout) {
                Step::Quit => break,
                Step::Refused => refused += 1,
                Step::Done => {}
            }
        }
        return Ok(if refused == 0 {
            ExitCode::SUCCESS
        } else {
            ExitCode::from(1)
        });
    }
    let mut editor: Editor<Names, DefaultHistory> = Editor::new()?;
    editor.set_helper(Some(Names));
    let history =
        std::env::var_os("HOME").map(|h| std::path::PathBuf::from(h).join(".hubo_history"));
    if let Some(h) = &history {
        let _ = editor.load_history(h);
    }
    println!(
        "hubo console on instance '{}': `help` lists the commands, Tab completes, Ctrl-D quits",
        instance.name()
    );
    loop {
        match editor.readline("hubo> ") {
            Ok(line) => {
                if !line.trim().is_empty() {
                    let _ = editor.add_history_entry(line.as_str());
                }
                if let Step::Quit = one(&mut session, &line, timeout) {
                    break;
                }
            }
            Err(rustyline::error::ReadlineError::Interrupted) => continue,
            Err(rustyline::error::ReadlineError::Eof) => break,
            Err(e) => return Err(e.into()),
        }
    }
    if let Some(h) = &history {
        let _ = editor.save_history(h);
    }
    Ok(ExitCode::SUCCESS)
}

enum Step {
    Done,
    Refused,
    Quit,
}

/// Runs one line and prints what came of it.
fn one(session: &mut Session<'_>, line: &str, timeout: Duration) -> Step {
    let words: Vec<&str> = line.split_whitespace().collect();
    match words.first().copied() {
        None => return Step::Done,
        Some("quit" | "exit") => return Step::Quit,
        Some("help") => {
            println!(
                "estop | release | home J|all | ctrl J|all on|off | zero J | null-ft S|all | null-imu | null-tilt T|all | init J|all | fet J on|off | beep J [--seconds S] | alarm J 1-4|off | gains J --kp N --ki N --kd N [--current] | comply J on|off | status J|all | quit"
            );
            return Step::Done;
        }
        _ => {}
    }
    match Line::try_parse_from(&words) {
        Err(e) => {
            // clap's message names the problem (unknown command, missing joint, bad on/off).
            print!("{}", e.render());
            Step::Refused
        }
        Ok(l) => match session.execute(&l.what, timeout) {
            Ok((ok, text)) => {
                println!("{}{text}", if ok { "" } else { "refused: " });
                if ok { Step::Done } else { Step::Refused }
            }
            Err(e) => {
                println!("error: {e:#}");
                Step::Refused
            }
        },
    }
}
