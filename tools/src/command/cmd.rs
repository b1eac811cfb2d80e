//! `hubo cmd`

use std::process::ExitCode;
use std::time::Duration;

use anyhow::Result;
use hubo_ipc::wire::{ALL_JOINTS, CommandCode, CommandRequest, CommandStatus};
use hubo_ipc::{Endpoint, Instance};

/// `hubo cmd estop|release`
#[derive(clap::Args, Debug)]
pub struct Args {
    #[command(subcommand)]
    what: What,
    /// How long to wait for hubod's reply, s.
    #[arg(long, default_value_t = 2.0, global = true, value_name = "S")]
    timeout: f64,
}

#[derive(clap::Subcommand, Debug, Clone, Copy)]
enum What {
    /// Hold the measured position of every joint and refuse references until release.
    Estop,
    /// Leave e-stop (joints keep holding until a new reference arrives).
    Release,
}

pub fn run(instance: &Instance, args: Args) -> Result<ExitCode> {
    let code = match args.what {
        What::Estop => CommandCode::EStop,
        What::Release => CommandCode::Release,
    };
    let reply = call(instance, CommandRequest::new(0, code, ALL_JOINTS), Duration::from_secs_f64(args.timeout.clamp(0.01, 60.0)))?;
    println!("{}", reply.message());
    Ok(match reply.status() {
        Some(CommandStatus::Ok) => ExitCode::SUCCESS,
        _ => ExitCode::from(1),
    })
}

/// Sends one command and waits for its reply.
pub fn call(instance: &Instance, req: CommandRequest, timeout: Duration) -> Result<hubo_ipc::wire::CommandReply> {
    let endpoint = Endpoint::new(instance, &format!("cmd-{}", std::process::id()))?;
    let mut client = endpoint.command_client()?;
    Ok(client.call(req, timeout)?)
}
