//! `hubo --remote ENDPOINT read|pose|cmd`: the same commands against a hubod on another machine,
//! through its `hubo-bridge` (Zenoh), authenticated with a user and a password.

use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Duration;

use anyhow::{Context, Result, bail};
use hubo_ipc::Instance;
use hubo_ipc::wire::{RefFrame, RefKind, RefMode};
use hubo_remote::{Credentials, Remote, Tls};

/// Where the bridge is and who we are.
#[derive(clap::Args, Debug, Clone)]
pub struct RemoteArgs {
    /// Reach hubod through its hubo-bridge at this Zenoh endpoint (tcp/HOST:7447, tls/HOST:7447)
    /// instead of this machine's shared memory (read, pose and cmd).
    #[arg(long, global = true, value_name = "ENDPOINT")]
    pub remote: Option<String>,
    /// User name for --remote [default: $HUBO_USER].
    #[arg(long, global = true, value_name = "NAME", env = "HUBO_USER")]
    pub user: Option<String>,
    /// File whose first line is the password for --remote (never on the command line).
    #[arg(long, global = true, value_name = "FILE", requires = "remote")]
    pub password_file: Option<PathBuf>,
    /// The CA certificate (PEM) that signed the bridge's, for tls/ endpoints.
    #[arg(long, global = true, value_name = "FILE", requires = "remote")]
    pub tls_ca: Option<String>,
}

/// Connects to the bridge serving `instance`.
pub fn connect(instance: &Instance, r: &RemoteArgs) -> Result<Remote> {
    let endpoint = r.remote.as_deref().context("--remote ENDPOINT")?;
    let credentials = match (&r.user, &r.password_file) {
        (Some(user), Some(file)) => Some(Credentials {
            user: user.clone(),
            password: Credentials::password_from(file).context("--password-file")?,
        }),
        (None, None) => None,
        (Some(_), None) => bail!("--user needs --password-file"),
        (None, Some(_)) => bail!("--password-file needs --user (or $HUBO_USER)"),
    };
    let tls = Tls {
        root_ca: r.tls_ca.clone(),
        ..Tls::default()
    };
    Remote::connect(endpoint, instance.name(), credentials.as_ref(), &tls)
}

/// The first state through the bridge, or an error that says why none came.
fn first_state(remote: &mut Remote) -> Result<Box<hubo_ipc::wire::StateFrame>> {
    remote.next_state(Duration::from_secs(3))?.with_context(|| {
        format!(
            "no state through the bridge within 3 s (is hubod running on instance '{}' beside it?)",
            remote.instance()
        )
    })
}

/// `hubo --remote E read [--json] [--watch]`, with the link's figures.
pub fn read(
    instance: &Instance,
    r: &RemoteArgs,
    json: bool,
    watch: bool,
    all: bool,
    interval: f64,
) -> Result<ExitCode> {
    let mut remote = connect(instance, r)?;
    loop {
        let f = first_state(&mut remote)?;
        let _ = remote.ping(Duration::from_secs(1));
        let link = remote.link();
        if json {
            let mut v = hubo_tools::show::json(&f, instance.name(), all);
            v["link"] = serde_json::json!({
                "endpoint": r.remote,
                "rtt_ms": link.rtt_s * 1e3,
                "received": link.received,
                "missed": link.missed,
                "drop_rate": link.drop_rate(),
            });
            v["bridge"] = remote
                .bridge_status(Duration::from_secs(1))
                .unwrap_or_else(|e| serde_json::json!({"error": format!("{e:#}")}));
            println!("{v}");
        } else {
            if watch {
                print!("\x1b[H\x1b[2J");
            }
            print!("{}", hubo_tools::show::table(&f, instance.name(), all));
            println!(
                "link   {}: round trip {:.2} ms, {} states received, {} missed ({:.2} %)",
                r.remote.as_deref().unwrap_or("?"),
                link.rtt_s * 1e3,
                link.received,
                link.missed,
                100.0 * link.drop_rate()
            );
        }
        if !watch {
            return Ok(ExitCode::SUCCESS);
        }
        std::thread::sleep(Duration::from_secs_f64(interval));
    }
}

/// `hubo --remote E pose J=RAD...`: over the network a pose is a stream, sent until the joints
/// are within `tolerance` of it (or `timeout`): a link that drops meanwhile holds them where they
/// are, as any silent stream.
pub fn pose(
    instance: &Instance,
    r: &RemoteArgs,
    goals: &[(usize, f64)],
    direct: bool,
    tolerance: f64,
    timeout: Duration,
) -> Result<ExitCode> {
    let mut remote = connect(instance, r)?;
    let state = first_state(&mut remote)?;
    super::pose::check_limits(goals, &state)?;
    if state.daemon_flags & hubo_ipc::wire::daemon_flags::ESTOP != 0 {
        hubo_tools::refuse!("hubod is in e-stop and refuses references: `hubo cmd release` first");
    }
    let mode = if direct {
        RefMode::Direct
    } else {
        RefMode::Filter
    };
    let mut frame = RefFrame::empty(RefKind::Stream);
    for &(slot, v) in goals {
        frame.set(slot, v, mode);
    }
    let mut progress = super::pose::Progress::new("streaming", tolerance, timeout);
    loop {
        remote.send_ref(&frame)?;
        let Some(f) = remote.next_state(Duration::from_millis(500))? else {
            if progress.timed_out() {
                bail!("no state through the bridge for 0.5 s: the link is down");
            }
            continue;
        };
        if let Some(code) = progress.check(&f, goals) {
            return Ok(code);
        }
    }
}
