//! `hubo-bridge`: hubod's state, stability, references and commands on the network, over Zenoh,
//! for authenticated operators only. See `hubo-bridge --help`.

use std::path::PathBuf;
use std::process::ExitCode;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};

use anyhow::{Context, Result};

use clap::Parser;
use zenoh::Wait;

/// Beside hubod: publish its state (decimated) and stability to the network and take references
/// and commands from it, over Zenoh, for authenticated users only.
#[derive(Parser, Debug)]
#[command(
    name = "hubo-bridge",
    version,
    after_help = "Every client must authenticate with a user and password of --users (Zenoh's user/password\n\
authentication; lines `user:password`); Zenoh's access control then lets those users reach this\n\
instance's keys (hubo/<instance>/...) and nothing else. With --tls-cert and --tls-key, listen on\n\
tls/HOST:PORT endpoints too. Remote references are always streams: when the link drops, hubod holds\n\
the joints after safety.ref_timeout_s. E-stops have a thread of their own. Clients:\n\
`hubo --remote tcp/HOST:7447 --user NAME --password-file F read|pose|cmd ...`.\n\
Example: hubo-bridge --listen tcp/0.0.0.0:7447 --users /etc/hubo/bridge-users --state-every 2"
)]
struct Args {
    /// Which hubod [default: $HUBO_INSTANCE, else "hubo"].
    #[arg(long, value_name = "NAME")]
    instance: Option<String>,
    /// Where to listen (Zenoh endpoints; repeat for several).
    #[arg(long, value_name = "ENDPOINT", default_value = "tcp/[::]:7447")]
    listen: Vec<String>,
    /// The users who may connect: a file of `user:password` lines (keep it private: 0600).
    #[arg(long, value_name = "FILE")]
    users: PathBuf,
    /// TLS certificate (PEM) for tls/ endpoints.
    #[arg(long, value_name = "FILE", requires = "tls_key")]
    tls_cert: Option<String>,
    /// TLS private key (PEM).
    #[arg(long, value_name = "FILE", requires = "tls_cert")]
    tls_key: Option<String>,
    /// Publish every N-th state (1: all of them, at hubod's rate).
    #[arg(long, value_name = "N", default_value_t = 1, value_parser = clap::value_parser!(u64).range(1..=1000))]
    state_every: u64,
}

fn main() -> ExitCode {
    tracing_subscriber::fmt()
        .with_env_filter(
            tracing_subscriber::EnvFilter::try_from_default_env()
                .unwrap_or_else(|_| "info,zenoh=warn".into()),
        )
        .with_writer(std::io::stderr)
        .init();
    match run(Args::parse()) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("hubo-bridge: {e:#}");
            ExitCode::from(2)
        }
    }
}

fn run(args: Args) -> Result<()> {
    let instance = hubo_ipc::Instance::resolve(args.instance.as_deref())?;
    let users = hubo_remote::users_of(&args.users)?;
    let tls = hubo_remote::Tls {
        certificate: args.tls_cert,
        private_key: args.tls_key,
        root_ca: None,
    };
    let config =
        hubo_remote::bridge_config(instance.name(), &args.listen, &args.users, &users, &tls)?;
    let session = zenoh::open(config)
        .wait()
        .map_err(|e| anyhow::anyhow!("starting Zenoh on {:?}: {e}", args.listen))?;
    tracing::info!(
        instance = instance.name(),
        "hubo-bridge listening on {:?} for {} user(s), every {} state(s)",
        args.listen,
        users.len(),
        args.state_every
    );
    let stop = Arc::new(AtomicBool::new(false));
    let s = stop.clone();
    ctrlc::set_handler(move || s.store(true, Ordering::Relaxed)).context("the stop signal")?;
    let settings = hubo_remote::bridge::Settings {
        state_every: args.state_every,
        ..Default::default()
    };
    hubo_remote::bridge::run(&session, &instance, &settings, &stop)?;
    let _ = session.close().wait();
    Ok(())
}
