//! `hubo`: the hubo-rs command line. See `hubo --help`.

use std::process::ExitCode;

use clap::{Parser, Subcommand};

mod command;

/// Talk to hubod: read the robot's state, move joints, send commands, measure.
#[derive(Parser, Debug)]
#[command(
    name = "hubo",
    version,
    after_help = "Exit codes: 0 ok, 1 the request failed (refused, timeout, joints not reached), 2 usage or connection error."
)]
struct Cli {
    /// Which hubod to talk to [default: $HUBO_INSTANCE, else "hubo"].
    #[arg(long, global = true, value_name = "NAME")]
    instance: Option<String>,
    #[command(flatten)]
    remote: command::remote::RemoteArgs,
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand, Debug)]
enum Command {
    /// Show the joints (goal, command, position, velocity, flags) and the loop figures.
    Read(command::read::Args),
    /// Move joints: `hubo pose REP=-1.57 LEP=-1.57 --wait`.
    Pose(command::pose::Args),
    /// Send a command to hubod: estop, release, board commands (home, ctrl, ...), status.
    Cmd(command::cmd::Args),
    /// The CAN boards' parameters (read at start): `params [J|all]`; `set-limits`, `set-home` (--write).
    Board(command::board::Args),
    /// Interactive board console (Hubo-ACH's): `hubo cmd` commands with history and completion.
    Console(command::console::Args),
    /// A short visible demo: moves the arms and shows them moving.
    Demo(command::demo::Args),
    /// Benchmarks: IPC latency against a Unix-socket baseline, loop wake-up latency.
    Bench(command::bench::Args),
    /// Draw the robot in its scene, with contact forces, as SVG (side and front views).
    View(command::view::Args),
    /// The robot in 3-D, live in the Rerun viewer (or --web in a browser), or FILE.mcap played back.
    Viz(command::viz::Args),
    /// Record every state (and stability) frame to MCAP, or in 3-D to .rrd; `export FILE --csv DIR`.
    Record(command::record::Args),
    /// A live view: loop figures, trajectory, stability, buses, joints (faults first).
    Top(command::top::Args),
    /// Trajectories: run a file inside hubod (--wait), cancel, or check it without moving.
    Traj(command::traj::Args),
    /// Walk (inside hubod's loop): --steps --length --side --turn --period, --stairs up|down; `stop`.
    Walk(command::walk::Args),
    /// Latency histogram of hubod's loop (wake-up, period, phases); --vs-cyclictest, --plot.
    Jitter(command::jitter::Args),
    /// Stability (thesis ch. 6): the live result of hubo-stability, or `check FILE` for a stance.
    Stability(command::stability::Args),
    /// Rerun one of the thesis's experiments in the simulator: tables, CSV, SVG, JSON.
    Experiment(command::experiment::Args),
    /// Mount a ladder and climb it (--rungs N), every change of stance gated by the stability estimate.
    Climb(command::climb::Args),
    /// Ladder scenes: `grid` writes the thesis's grid of inclines × rung spacings (§5.2.2).
    Ladder(command::ladder::Args),
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    let result = hubo_ipc::Instance::resolve(cli.instance.as_deref())
        .map_err(anyhow::Error::from)
        .and_then(|instance| match (cli.command, cli.remote.remote.is_some()) {
            (Command::Read(a), true) => command::read::run_remote(&instance, &cli.remote, a),
            (Command::Pose(a), true) => command::pose::run_remote(&instance, &cli.remote, a),
            (Command::Cmd(a), true) => command::remote::connect(&instance, &cli.remote)
                .and_then(|r| command::cmd::run_remote(&instance, r, a)),
            (Command::Bench(a), true) => command::bench::run_remote(&instance, &cli.remote, a),
            (_, true) => Err(anyhow::anyhow!(
                "--remote works with read, pose, cmd and bench remote (the others need this machine's shared memory)"
            )),
            (command, false) => match command {
            Command::Read(a) => command::read::run(&instance, a),
            Command::Pose(a) => command::pose::run(&instance, a),
            Command::Cmd(a) => command::cmd::run(&instance, a),
            Command::Console(a) => command::console::run(&instance, a),
            Command::Board(a) => command::board::run(&instance, a),
            Command::Demo(a) => command::demo::run(&instance, a),
            Command::Bench(a) => command::bench::run(&instance, a),
            Command::View(a) => command::view::run(&instance, a),
            Command::Viz(a) => command::viz::run(&instance, a),
            Command::Stability(a) => command::stability::run(&instance, a),
            Command::Jitter(a) => command::jitter::run(&instance, a),
            Command::Traj(a) => command::traj::run(&instance, a),
            Command::Walk(a) => command::walk::run(&instance, a),
            Command::Climb(a) => command::climb::run(&instance, a),
            Command::Top(a) => command::top::run(&instance, a),
            Command::Record(a) => command::record::run(&instance, a),
            // In-process simulators: no hubod involved.
            Command::Experiment(a) => command::experiment::run(a),
            Command::Ladder(a) => command::ladder::run(a),
            },
        });
    hubo_tools::exit::report(result)
}
