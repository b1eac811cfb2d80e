//! hubo-rs over the network, on Zenoh (Eclipse's pub/sub/query protocol; no home-made relay).
//!
//! `hubo-bridge` runs beside hubod, a local client of its shared memory, and a Zenoh router to
//! the network: it publishes the state (decimated) and the stability result, and takes
//! references and commands from authenticated remote clients (Zenoh's user/password
//! authentication, its access control, TLS if configured). [`Remote`] is the client end the CLI
//! (`hubo --remote ENDPOINT`) uses.
//!
//! Safety over the network: a remote reference is always a stream (the bridge makes it one), so
//! when the link drops hubod holds the joints after `safety.ref_timeout_s`; each remote client
//! has a reference sender of its own, so one client's silence holds its joints only; e-stops are
//! taken by a thread of their own, never behind another command.
//!
//! The payloads are the wire types' own bytes (`hubo_ipc::wire`, `Pod`), checked on receipt as
//! from any other peer.

use std::path::Path;
use std::time::{Duration, Instant};

use anyhow::{Context, Result, bail};
use bytemuck::{Pod, Zeroable};
use hubo_ipc::wire::{CommandReply, CommandRequest, RefFrame, StabilityFrame, StateFrame};
use serde_json::json;
use zenoh::Wait;

pub mod bridge;

/// The key expressions of one instance.
pub mod keys {
    /// State frames (the bridge puts, decimated).
    pub fn state(instance: &str) -> String {
        format!("hubo/{instance}/state")
    }
    /// Stability results.
    pub fn stability(instance: &str) -> String {
        format!("hubo/{instance}/stability")
    }
    /// Remote references ([`super::RemoteRef`]).
    pub fn refs(instance: &str) -> String {
        format!("hubo/{instance}/ref")
    }
    /// Commands (a query with a `CommandRequest`, answered with a `CommandReply`).
    pub fn commands(instance: &str) -> String {
        format!("hubo/{instance}/cmd")
    }
    /// Echo, for the link's round-trip time.
    pub fn ping(instance: &str) -> String {
        format!("hubo/{instance}/ping")
    }
    /// The bridge's status (JSON).
    pub fn status(instance: &str) -> String {
        format!("hubo/{instance}/bridge")
    }
    /// Everything of the instance (for access control).
    pub fn all(instance: &str) -> String {
        format!("hubo/{instance}/**")
    }
}

/// The links' lease, ms: a link silent this long is closed at both ends (a client then
/// reconnects when it can). Zenoh's default is 10 s; hubod holds a silent stream's joints after
/// `safety.ref_timeout_s` whatever this is.
pub const LEASE_MS: u64 = 3000;

/// Remote clients the bridge keeps a reference sender for at once.
pub const MAX_REMOTE_CLIENTS: usize = 8;

/// A reference frame from a remote client, with the client's id (chosen by it at random): the
/// bridge gives each id a reference sender of its own. The frame's `header.seq` numbers the
/// client's references (+1 each), for the bridge's count of what the link lost.
#[repr(C)]
#[derive(Debug, Clone, Copy, Pod, Zeroable)]
pub struct RemoteRef {
    /// The client's id (not 0).
    pub client: u64,
    /// The frame.
    pub frame: RefFrame,
}

/// `T` from exactly its bytes (a `Pod`: any bits are a value; the header is checked later).
pub fn from_bytes<T: Pod>(bytes: &[u8]) -> Option<T> {
    (bytes.len() == std::mem::size_of::<T>()).then(|| bytemuck::pod_read_unaligned(bytes))
}

/// A user name and password for Zenoh's authentication.
#[derive(Debug, Clone)]
pub struct Credentials {
    /// User.
    pub user: String,
    /// Password.
    pub password: String,
}

impl Credentials {
    /// The password in `path`: its first line (a password never goes on a command line).
    pub fn password_from(path: &Path) -> Result<String> {
        let text = std::fs::read_to_string(path)
            .with_context(|| format!("reading the password file {}", path.display()))?;
        let password = text.lines().next().unwrap_or("").trim().to_owned();
        if password.is_empty() {
            bail!(
                "the password file {}: its first line is empty",
                path.display()
            );
        }
        Ok(password)
    }

    /// From a file of `user:password` lines (its first line), as the bridge's users file.
    pub fn from_file(path: &Path) -> Result<Self> {
        let text = std::fs::read_to_string(path)
            .with_context(|| format!("reading the credentials in {}", path.display()))?;
        let line = text
            .lines()
            .map(str::trim)
            .find(|l| !l.is_empty() && !l.starts_with('#'))
            .with_context(|| format!("{}: no user:password line", path.display()))?;
        let Some((user, password)) = line.split_once(':') else {
            bail!("{}: a line must be user:password", path.display());
        };
        if user.is_empty() || password.is_empty() {
            bail!("{}: empty user or password", path.display());
        }
        Ok(Self {
            user: user.to_owned(),
            password: password.to_owned(),
        })
    }
}

/// The user names of a bridge's users file: lines `user:password` (`#` comments, blank lines).
/// Refused, naming the file and the line, when a line is not `user:password`, when there is no
/// user, or when anyone but its owner may read it (passwords: like ssh, 0600 or stricter).
pub fn users_of(path: &Path) -> Result<Vec<String>> {
    use std::os::unix::fs::PermissionsExt;
    let shown = path.display();
    let mode = std::fs::metadata(path)
        .with_context(|| format!("--users {shown}"))?
        .permissions()
        .mode();
    if mode & 0o077 != 0 {
        bail!(
            "--users {shown}: mode {:o} lets others read the passwords; it must be 0600 (chmod 600 {shown})",
            mode & 0o777
        );
    }
    let text = std::fs::read_to_string(path).with_context(|| format!("reading --users {shown}"))?;
    let mut users = Vec::new();
    for (n, line) in text.lines().enumerate() {
        let line = line.trim();
        if line.is_empty() || line.starts_with('#') {
            continue;
        }
        match line.split_once(':') {
            Some((u, p)) if !u.is_empty() && !p.is_empty() => users.push(u.to_owned()),
            _ => bail!(
                "--users {shown} line {}: not `user:password` (both non-empty)",
                n + 1
            ),
        }
    }
    if users.is_empty() {
        bail!(
            "--users {shown}: no `user:password` line; the bridge serves authenticated users only"
        );
    }
    Ok(users)
}

/// TLS files (PEM): the bridge's certificate and key, and the CA a client trusts.
#[derive(Debug, Clone, Default)]
pub struct Tls {
    /// The bridge's certificate.
    pub certificate: Option<String>,
    /// The bridge's private key.
    pub private_key: Option<String>,
    /// The CA that signed the bridge's certificate (clients).
    pub root_ca: Option<String>,
}

/// The bridge's Zenoh configuration: a router listening on `listen`, every transport
/// authenticated against `users_file` (`user:password` lines), and access control that lets
/// those users reach this instance's keys and nothing else.
pub fn bridge_config(
    instance: &str,
    listen: &[String],
    users_file: &Path,
    users: &[String],
    tls: &Tls,
) -> Result<zenoh::Config> {
    let own = Credentials::from_file(users_file)?;
    let mut link = json!({"tx": {"lease": LEASE_MS}});
    if let (Some(c), Some(k)) = (&tls.certificate, &tls.private_key) {
        link["tls"] = json!({"listen_certificate": c, "listen_private_key": k});
    }
    let everything = [
        "put",
        "delete",
        "declare_subscriber",
        "query",
        "reply",
        "declare_queryable",
    ];
    let config = json!({
        "mode": "router",
        "adminspace": {"enabled": false, "permissions": {"read": false, "write": false}},
        "listen": {"endpoints": listen},
        "scouting": {"multicast": {"enabled": false}, "gossip": {"enabled": false}},
        "transport": {
            "auth": {"usrpwd": {
                "user": own.user,
                "password": own.password,
                "dictionary_file": users_file.display().to_string(),
            }},
            "link": link,
        },
        "access_control": {
            "enabled": true,
            "default_permission": "deny",
            "rules": [{
                "id": "hubo-instance",
                "messages": everything,
                "flows": ["ingress", "egress"],
                "permission": "allow",
                "key_exprs": [keys::all(instance)],
            }],
            "subjects": [{"id": "operators", "usernames": users}],
            "policies": [{"rules": ["hubo-instance"], "subjects": ["operators"]}],
        },
    });
    zenoh::Config::from_json5(&config.to_string())
        .map_err(|e| anyhow::anyhow!("the bridge's Zenoh configuration: {e}"))
}

/// A remote client's Zenoh configuration: a client of the bridge at `endpoint`
/// (`tcp/HOST:PORT` or `tls/HOST:PORT`), with `credentials`.
pub fn client_config(
    endpoint: &str,
    credentials: Option<&Credentials>,
    tls: &Tls,
) -> Result<zenoh::Config> {
    let auth = match credentials {
        Some(c) => json!({"usrpwd": {"user": c.user, "password": c.password}}),
        None => json!({}),
    };
    let mut link = json!({"tx": {"lease": LEASE_MS}});
    if let Some(ca) = &tls.root_ca {
        link["tls"] = json!({"root_ca_certificate": ca});
    }
    let config = json!({
        "mode": "client",
        "connect": {"endpoints": [endpoint], "timeout_ms": {"client": 5000}},
        "scouting": {"multicast": {"enabled": false}, "gossip": {"enabled": false}},
        "transport": {"auth": auth, "link": link},
    });
    zenoh::Config::from_json5(&config.to_string())
        .map_err(|e| anyhow::anyhow!("the Zenoh configuration for '{endpoint}': {e}"))
}

/// What a remote client measured about its link.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct LinkStats {
    /// State frames received.
    pub received: u64,
    /// State frames the bridge published that never arrived (gaps in its numbering).
    pub missed: u64,
    /// The last round trip of a ping, s (NaN before the first).
    pub rtt_s: f64,
}

impl LinkStats {
    /// Missed over published, 0-1.
    pub fn drop_rate(&self) -> f64 {
        let all = self.received + self.missed;
        if all == 0 {
            0.0
        } else {
            self.missed as f64 / all as f64
        }
    }
}

/// Counts the bridge's publication numbers as they arrive: gaps are frames lost on the link.
#[derive(Debug, Clone, Copy, Default)]
pub struct GapCounter {
    last: Option<u64>,
    /// Received, missed.
    pub stats: LinkStats,
}

impl GapCounter {
    /// Publication `n` arrived.
    pub fn saw(&mut self, n: u64) {
        if let Some(last) = self.last
            && n > last
        {
            self.stats.missed += n - last - 1;
        }
        if self.last.is_none_or(|l| n > l) {
            self.last = Some(n);
        }
        self.stats.received += 1;
    }
}

/// What the bridge puts on the state key: its publication number, then the state frame.
#[repr(C)]
#[derive(Debug, Clone, Copy, Pod, Zeroable)]
pub struct RemoteState {
    /// +1 per publication (decimation is not a gap).
    pub publication: u64,
    /// The frame.
    pub frame: StateFrame,
}

/// A client of a remote hubod, through its bridge.
pub struct Remote {
    instance: String,
    session: zenoh::Session,
    states: zenoh::pubsub::Subscriber<zenoh::handlers::RingChannelHandler<zenoh::sample::Sample>>,
    stability:
        zenoh::pubsub::Subscriber<zenoh::handlers::RingChannelHandler<zenoh::sample::Sample>>,
    refs: zenoh::pubsub::Publisher<'static>,
    client: u64,
    ref_seq: u64,
    gaps: GapCounter,
    rtt_s: f64,
}

impl Remote {
    /// Connects to the bridge at `endpoint` serving `instance`. An unreachable bridge, or one
    /// that refuses the credentials, is an error that says so.
    pub fn connect(
        endpoint: &str,
        instance: &str,
        credentials: Option<&Credentials>,
        tls: &Tls,
    ) -> Result<Self> {
        let config = client_config(endpoint, credentials, tls)?;
        let session = zenoh::open(config).wait().map_err(|e| {
            anyhow::anyhow!(
                "could not reach hubo-bridge at '{endpoint}' ({e}): is it running there, and are the user and password right?"
            )
        })?;
        let states = session
            .declare_subscriber(keys::state(instance))
            .with(zenoh::handlers::RingChannel::new(4))
            .wait()
            .map_err(|e| anyhow::anyhow!("subscribing to the state: {e}"))?;
        let stability = session
            .declare_subscriber(keys::stability(instance))
            .with(zenoh::handlers::RingChannel::new(1))
            .wait()
            .map_err(|e| anyhow::anyhow!("subscribing to the stability result: {e}"))?;
        let refs = session
            .declare_publisher(keys::refs(instance))
            .congestion_control(zenoh::qos::CongestionControl::Drop)
            .priority(zenoh::qos::Priority::InteractiveHigh)
            .express(true)
            .wait()
            .map_err(|e| anyhow::anyhow!("declaring the reference publisher: {e}"))?;
        let client = (u64::from(std::process::id()) << 32 ^ hubo_ipc::monotonic_ns()) | 1;
        Ok(Self {
            instance: instance.to_owned(),
            session,
            states,
            stability,
            refs,
            client,
            ref_seq: 0,
            gaps: GapCounter::default(),
            rtt_s: f64::NAN,
        })
    }

    /// The instance served.
    pub fn instance(&self) -> &str {
        &self.instance
    }

    /// The next state the bridge publishes (the newest when several wait), within `timeout`.
    pub fn next_state(&mut self, timeout: Duration) -> Result<Option<Box<StateFrame>>> {
        let mut newest = None;
        while let Ok(Some(sample)) = self.states.try_recv() {
            newest = Some(self.take(&sample)?);
        }
        if newest.is_some() {
            return Ok(newest);
        }
        self.each_state(timeout)
    }

    /// The oldest state not yet taken, within `timeout`: every state that arrives, in order
    /// (four wait at most; older ones are dropped and counted as missed).
    pub fn each_state(&mut self, timeout: Duration) -> Result<Option<Box<StateFrame>>> {
        match self.states.recv_deadline(Instant::now() + timeout) {
            Ok(Some(sample)) => self.take(&sample).map(Some),
            Ok(None) => Ok(None),
            Err(e) => bail!("the state subscription ended: {e}"),
        }
    }

    /// A sample's state, checked, its publication number counted.
    fn take(&mut self, sample: &zenoh::sample::Sample) -> Result<Box<StateFrame>> {
        let bytes = sample.payload().to_bytes();
        let Some(s) = from_bytes::<RemoteState>(&bytes) else {
            bail!(
                "a state of {} bytes from the bridge: this program expects {} (rebuild both from the same source)",
                bytes.len(),
                std::mem::size_of::<RemoteState>()
            );
        };
        s.frame.header.check()?;
        self.gaps.saw(s.publication);
        Ok(Box::new(s.frame))
    }

    /// Sends a reference frame (a stream: held by hubod when this client goes silent). Its
    /// header's sequence number counts this client's references, so the bridge sees gaps.
    pub fn send_ref(&mut self, frame: &RefFrame) -> Result<()> {
        self.ref_seq += 1;
        let mut r = RemoteRef {
            client: self.client,
            frame: *frame,
        };
        r.frame.header.seq = self.ref_seq;
        self.refs
            .put(bytemuck::bytes_of(&r).to_vec())
            .wait()
            .map_err(|e| anyhow::anyhow!("sending the reference: {e}"))
    }

    /// Sends a command and waits up to `timeout` for hubod's reply through the bridge.
    pub fn command(&self, req: &CommandRequest, timeout: Duration) -> Result<CommandReply> {
        let priority = if req.code == hubo_ipc::wire::CommandCode::EStop as u32 {
            zenoh::qos::Priority::RealTime
        } else {
            zenoh::qos::Priority::InteractiveHigh
        };
        let replies = self
            .session
            .get(keys::commands(&self.instance))
            .payload(bytemuck::bytes_of(req).to_vec())
            .priority(priority)
            .timeout(timeout)
            .wait()
            .map_err(|e| anyhow::anyhow!("sending the command: {e}"))?;
        match replies.recv() {
            Ok(reply) => match reply.result() {
                Ok(sample) => {
                    let bytes = sample.payload().to_bytes();
                    let r = from_bytes::<CommandReply>(&bytes)
                        .context("a reply of the wrong size from the bridge")?;
                    r.header.check()?;
                    Ok(r)
                }
                Err(e) => bail!(
                    "the bridge could not pass the command on: {}",
                    String::from_utf8_lossy(&e.payload().to_bytes())
                ),
            },
            Err(_) => bail!(
                "no reply from hubo-bridge within {timeout:?} (the link is down, or no bridge serves instance '{}')",
                self.instance
            ),
        }
    }

    /// One ping's round trip through the bridge.
    pub fn ping(&mut self, timeout: Duration) -> Result<Duration> {
        let t = Instant::now();
        let replies = self
            .session
            .get(keys::ping(&self.instance))
            .timeout(timeout)
            .wait()
            .map_err(|e| anyhow::anyhow!("ping: {e}"))?;
        match replies.recv() {
            Ok(_) => {
                let rtt = t.elapsed();
                self.rtt_s = rtt.as_secs_f64();
                Ok(rtt)
            }
            Err(_) => bail!("no answer to a ping within {timeout:?}"),
        }
    }

    /// The newest stability result the bridge passed on, within `timeout` (`None`: none came,
    /// so no stability process runs beside hubod).
    pub fn stability(&self, timeout: Duration) -> Result<Option<StabilityFrame>> {
        let mut newest = None;
        while let Ok(Some(s)) = self.stability.try_recv() {
            newest = Some(s);
        }
        let sample = match newest {
            Some(s) => s,
            None => match self.stability.recv_deadline(Instant::now() + timeout) {
                Ok(Some(s)) => s,
                Ok(None) => return Ok(None),
                Err(e) => bail!("the stability subscription ended: {e}"),
            },
        };
        Ok(stability_from(&sample.payload().to_bytes()))
    }

    /// The link as measured so far.
    pub fn link(&self) -> LinkStats {
        LinkStats {
            rtt_s: self.rtt_s,
            ..self.gaps.stats
        }
    }

    /// The bridge's status (JSON), within `timeout`.
    pub fn bridge_status(&self, timeout: Duration) -> Result<serde_json::Value> {
        let replies = self
            .session
            .get(keys::status(&self.instance))
            .timeout(timeout)
            .wait()
            .map_err(|e| anyhow::anyhow!("bridge status: {e}"))?;
        let reply = replies
            .recv()
            .map_err(|_| anyhow::anyhow!("no bridge status within {timeout:?}"))?;
        let sample = reply
            .result()
            .map_err(|_| anyhow::anyhow!("the bridge refused its status"))?;
        Ok(serde_json::from_slice(&sample.payload().to_bytes())?)
    }
}

/// The stability result as the bridge puts it (the frame's bytes).
pub fn stability_from(bytes: &[u8]) -> Option<StabilityFrame> {
    from_bytes::<StabilityFrame>(bytes).filter(|f| f.header.check().is_ok())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn gaps_in_the_publication_numbers_are_counted_as_missed() {
        let mut g = GapCounter::default();
        for n in [1, 2, 3, 6, 7, 7, 5, 10] {
            g.saw(n);
        }
        assert_eq!(g.stats.received, 8);
        assert_eq!(g.stats.missed, 2 + 2);
        assert!((g.stats.drop_rate() - 4.0 / 12.0).abs() < 1e-12);
    }

    #[test]
    fn both_configurations_are_valid_zenoh_configurations() {
        let dir = std::env::temp_dir().join(format!("hubo-remote-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let users = dir.join("users.txt");
        std::fs::write(&users, "# the bridge's users\noperator:s3cret\n").unwrap();
        assert_eq!(Credentials::from_file(&users).unwrap().user, "operator");
        use std::os::unix::fs::PermissionsExt;
        let e = users_of(&users).unwrap_err().to_string();
        assert!(
            e.contains("lets others read") && e.contains("chmod 600"),
            "{e}"
        );
        std::fs::set_permissions(&users, std::fs::Permissions::from_mode(0o600)).unwrap();
        assert_eq!(users_of(&users).unwrap(), ["operator"]);
        bridge_config(
            "hubo",
            &["tcp/127.0.0.1:7447".into()],
            &users,
            &["operator".into()],
            &Tls::default(),
        )
        .unwrap();
        client_config("tcp/127.0.0.1:7447", None, &Tls::default()).unwrap();
        std::fs::write(&users, "operator:s3cret\nnocolon\n").unwrap();
        let e = users_of(&users).unwrap_err().to_string();
        assert!(e.contains("line 2: not `user:password`"), "{e}");
        std::fs::write(&users, "# nobody\n").unwrap();
        assert!(
            users_of(&users)
                .unwrap_err()
                .to_string()
                .contains("no `user:password` line")
        );
        std::fs::write(&users, "nocolon\n").unwrap();
        assert!(Credentials::from_file(&users).is_err());
        let _ = std::fs::remove_dir_all(dir);
    }

    #[test]
    fn a_payload_of_the_wrong_size_is_refused() {
        assert!(from_bytes::<RemoteRef>(&[0u8; 3]).is_none());
        let r = RemoteRef {
            client: 7,
            frame: RefFrame::empty(hubo_ipc::wire::RefKind::Stream),
        };
        let back: RemoteRef = from_bytes(bytemuck::bytes_of(&r)).unwrap();
        assert_eq!(back.client, 7);
    }
}
