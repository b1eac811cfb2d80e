//! `hubo`: the hubo-rs command line. See `hubo --help`.

use std::process::ExitCode;

use clap::{Parser, Subcommand};

mod command;

/// Talk to hubod: read the robot's state, move joints, send commands, measure.
#[derive(Parser, Debug)]
#[command(name = "hubo", version, after_help = "Exit codes: 0 ok, 1 the request failed (refused, timeout, joints not reached), 2 usage or connection error.")]
struct Cli {
    /// Which hubod to talk to [default: $HUBO_INSTANCE, else "hubo"].
    #[arg(long, global = true, value_name = "NAME")]
    instance: Option<String>,
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand, Debug)]
enum Command {
    /// Show the joints (goal, command, position, velocity, flags) and the loop figures.
    Read(command::read::Args),
    /// Move joints: `hubo pose REP=-1.57 LEP=-1.57 --wait`.
    Pose(command::pose::Args),
    /// Send a command to hubod: estop, release.
    Cmd(command::cmd::Args),
    /// A short visible demo: moves the arms and shows them moving.
    Demo(command::demo::Args),
    /// Benchmarks: IPC latency against a Unix-socket baseline, loop wake-up latency.
    Bench(command::bench::Args),
    /// Draw the robot in its scene, with contact forces, as SVG (side and front views).
    View(command::view::Args),
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    let result = hubo_ipc::Instance::resolve(cli.instance.as_deref()).map_err(anyhow::Error::from).and_then(|instance| match cli.command {
        Command::Read(a) => command::read::run(&instance, a),
        Command::Pose(a) => command::pose::run(&instance, a),
        Command::Cmd(a) => command::cmd::run(&instance, a),
        Command::Demo(a) => command::demo::run(&instance, a),
        Command::Bench(a) => command::bench::run(&instance, a),
        Command::View(a) => command::view::run(&instance, a),
    });
    match result {
        Ok(code) => code,
        // Output piped into `head` and closed: not an error (as ripgrep does).
        Err(e) if e.chain().any(|c| c.downcast_ref::<std::io::Error>().is_some_and(|io| io.kind() == std::io::ErrorKind::BrokenPipe)) => {
            ExitCode::SUCCESS
        }
        Err(e) => {
            eprintln!("hubo: {e:#}");
            ExitCode::from(2)
        }
    }
}
