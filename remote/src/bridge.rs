//! `hubo-bridge`'s work: hubod's shared memory on one side, a Zenoh router on the other.
//!
//! Zenoh calls back on its own threads; iceoryx2's ports are single-threaded, so the callbacks
//! only queue (bounded) and one thread owns the ports and does the forwarding. E-stops have a
//! queue, a thread and a command client of their own (with the out-of-band socket behind it),
//! so no other command is ever in front of one.

use std::collections::HashMap;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc::{Receiver, SyncSender, TrySendError, sync_channel};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use anyhow::Result;
use hubo_ipc::wire::{CommandCode, CommandReply, CommandRequest, CommandStatus, RefKind};
use hubo_ipc::{Endpoint, Instance};
use serde_json::json;
use zenoh::Wait;

use crate::{GapCounter, MAX_REMOTE_CLIENTS, RemoteRef, RemoteState, from_bytes, keys};

/// How the bridge runs.
#[derive(Debug, Clone)]
pub struct Settings {
    /// Publish every `state_every`-th state (1: every one).
    pub state_every: u64,
    /// A remote client silent this long loses its reference sender (hubod held its joints long
    /// before, after `safety.ref_timeout_s`).
    pub client_idle: Duration,
    /// How long a command waits for hubod.
    pub command_timeout: Duration,
}

impl Default for Settings {
    fn default() -> Self {
        Self {
            state_every: 1,
            client_idle: Duration::from_secs(10),
            command_timeout: Duration::from_secs(2),
        }
    }
}

/// Counters for the bridge's status.
#[derive(Debug, Clone, Default)]
struct Counters {
    states_published: u64,
    refs_forwarded: u64,
    refs_dropped: u64,
    commands: u64,
    estops: u64,
    clients: usize,
    hubod: &'static str,
}

/// Runs the bridge of `instance` on `session` until `stop` is set.
pub fn run(
    session: &zenoh::Session,
    instance: &Instance,
    settings: &Settings,
    stop: &AtomicBool,
) -> Result<()> {
    let name = instance.name().to_owned();
    let z = |e: zenoh::Error| anyhow::anyhow!("{e}");
    let state_pub = session
        .declare_publisher(keys::state(&name))
        .congestion_control(zenoh::qos::CongestionControl::Drop)
        .priority(zenoh::qos::Priority::DataHigh)
        .express(true)
        .wait()
        .map_err(z)?;
    let stability_pub = session
        .declare_publisher(keys::stability(&name))
        .congestion_control(zenoh::qos::CongestionControl::Drop)
        .wait()
        .map_err(z)?;
    let (ref_tx, ref_rx) = sync_channel::<RemoteRef>(256);
    let dropped_at_door = Arc::new(std::sync::atomic::AtomicU64::new(0));
    let dropped = dropped_at_door.clone();
    let _refs = session
        .declare_subscriber(keys::refs(&name))
        .callback(move |sample| {
            let bytes = sample.payload().to_bytes();
            match from_bytes::<RemoteRef>(&bytes) {
                Some(r) if r.client != 0 => {
                    if ref_tx.try_send(r).is_err() {
                        dropped.fetch_add(1, Ordering::Relaxed);
                    }
                }
                _ => {
                    dropped.fetch_add(1, Ordering::Relaxed);
                }
            }
        })
        .wait()
        .map_err(z)?;
    let (cmd_tx, cmd_rx) = sync_channel::<zenoh::query::Query>(64);
    let (estop_tx, estop_rx) = sync_channel::<zenoh::query::Query>(64);
    let _commands = session
        .declare_queryable(keys::commands(&name))
        .callback(move |query| route_command(query, &estop_tx, &cmd_tx))
        .wait()
        .map_err(z)?;
    let _ping = session
        .declare_queryable(keys::ping(&name))
        .callback(|query| {
            let _ = query
                .reply(query.key_expr().clone(), Vec::<u8>::new())
                .wait();
        })
        .wait()
        .map_err(z)?;
    let status = Arc::new(Mutex::new(json!({})));
    let shown = status.clone();
    let _status = session
        .declare_queryable(keys::status(&name))
        .callback(move |query| {
            let text = shown.lock().map(|s| s.to_string()).unwrap_or_default();
            let _ = query
                .reply(query.key_expr().clone(), text.into_bytes())
                .wait();
        })
        .wait()
        .map_err(z)?;
    let estops = std::thread::Builder::new()
        .name("bridge-estop".into())
        .spawn({
            let instance = instance.clone();
            move || estop_worker(&instance, &estop_rx)
        })?;

    let mut counters = Counters {
        hubod: "waiting",
        ..Counters::default()
    };
    let mut ports: Option<Ports> = None;
    let mut publication = 0u64;
    let mut seen = 0u64;
    let mut last_status = Instant::now() - Duration::from_secs(1);
    while !stop.load(Ordering::Relaxed) {
        let p = match &mut ports {
            Some(p) => p,
            None => match Ports::open(instance) {
                Ok(p) => {
                    counters.hubod = "running";
                    tracing::info!("connected to hubod on instance '{name}'");
                    ports.insert(p)
                }
                Err(_) => {
                    counters.hubod = "waiting";
                    answer_all(&cmd_rx, "hubod is not running beside the bridge");
                    std::thread::sleep(Duration::from_millis(200));
                    continue;
                }
            },
        };
        while let Ok(r) = ref_rx.try_recv() {
            if p.forward(r) {
                counters.refs_forwarded += 1;
            } else {
                counters.refs_dropped += 1;
            }
        }
        while let Ok(q) = cmd_rx.try_recv() {
            counters.commands += 1;
            let reply = p.command(&q, settings.command_timeout);
            reply_to(&q, &reply);
        }
        match p.state.wait(Duration::from_millis(2)) {
            Ok(Some(frame)) => {
                p.last_state = Instant::now();
                seen += 1;
                if seen.is_multiple_of(settings.state_every) {
                    publication += 1;
                    let s = RemoteState { publication, frame };
                    if state_pub
                        .put(bytemuck::bytes_of(&s).to_vec())
                        .wait()
                        .is_ok()
                    {
                        counters.states_published += 1;
                    }
                }
            }
            Ok(None) => {}
            Err(e) => tracing::warn!("reading hubod's state: {e}"),
        }
        if let Some(st) = &p.stability
            && let Ok(Some(f)) = st.latest()
            && f.header.seq != p.stability_seq
        {
            p.stability_seq = f.header.seq;
            let _ = stability_pub.put(bytemuck::bytes_of(&f).to_vec()).wait();
        }
        p.forget_idle(settings.client_idle);
        counters.clients = p.senders.len();
        // hubod gone (stopped, restarted): open its channels again (below, once `p` is done).
        let reconnect = p.last_state.elapsed() > Duration::from_secs(2);
        if last_status.elapsed() >= STATUS_EVERY {
            last_status = Instant::now();
            // A stability process started after the bridge.
            if p.stability.is_none() {
                p.stability = p.endpoint.stability_reader().ok();
            }
            counters.refs_dropped += dropped_at_door.swap(0, Ordering::Relaxed);
            counters.estops = ESTOPS.load(Ordering::Relaxed);
            if let Ok(mut s) = status.lock() {
                *s = json!({
                    "instance": name,
                    "hubod": counters.hubod,
                    "state_every": settings.state_every,
                    "states_published": counters.states_published,
                    "remote_clients": counters.clients,
                    "clients": p.clients_json(),
                    "refs_forwarded": counters.refs_forwarded,
                    "refs_dropped": counters.refs_dropped,
                    "commands": counters.commands,
                    "estops": counters.estops,
                });
            }
        }
        if reconnect {
            tracing::warn!("no state from hubod for 2 s: reconnecting");
            counters.hubod = "waiting";
            ports = None;
        }
    }
    drop(_commands);
    let _ = estops.join();
    Ok(())
}

/// How often the status (and the search for a stability process) is refreshed.
const STATUS_EVERY: Duration = Duration::from_millis(200);

static ESTOPS: std::sync::atomic::AtomicU64 = std::sync::atomic::AtomicU64::new(0);

/// A command query to its queue: e-stops to theirs, the rest to the main one (a full queue is
/// answered at once: the bridge is not a buffer for a flood).
fn route_command(
    query: zenoh::query::Query,
    estops: &SyncSender<zenoh::query::Query>,
    others: &SyncSender<zenoh::query::Query>,
) {
    let Some(req) = query
        .payload()
        .and_then(|p| from_bytes::<CommandRequest>(&p.to_bytes()))
    else {
        let _ = query
            .reply_err(b"a command must be one CommandRequest (hubo_ipc::wire)".to_vec())
            .wait();
        return;
    };
    let queue = if req.code == CommandCode::EStop as u32 {
        estops
    } else {
        others
    };
    if let Err(TrySendError::Full(q) | TrySendError::Disconnected(q)) = queue.try_send(query) {
        reply_to(
            &q,
            &CommandReply::new(
                req.id,
                CommandStatus::Refused,
                "hubo-bridge is busy: too many commands waiting",
            ),
        );
    }
}

fn reply_to(query: &zenoh::query::Query, reply: &CommandReply) {
    let _ = query
        .reply(query.key_expr().clone(), bytemuck::bytes_of(reply).to_vec())
        .wait();
}

fn answer_all(queue: &Receiver<zenoh::query::Query>, why: &str) {
    while let Ok(q) = queue.try_recv() {
        let id = q
            .payload()
            .and_then(|p| from_bytes::<CommandRequest>(&p.to_bytes()))
            .map_or(0, |r| r.id);
        reply_to(&q, &CommandReply::new(id, CommandStatus::Refused, why));
    }
}

/// The e-stop thread: its own command client; the out-of-band socket when that fails.
fn estop_worker(instance: &Instance, queue: &Receiver<zenoh::query::Query>) {
    let mut client: Option<(hubo_ipc::CommandClient, Endpoint)> = None;
    while let Ok(q) = queue.recv() {
        ESTOPS.fetch_add(1, Ordering::Relaxed);
        let Some(req) = q
            .payload()
            .and_then(|p| from_bytes::<CommandRequest>(&p.to_bytes()))
        else {
            continue;
        };
        if client.is_none()
            && let Ok(e) = Endpoint::new(instance, &format!("bridge-estop-{}", std::process::id()))
            && let Ok(c) = e.command_client()
        {
            client = Some((c, e));
        }
        let via_channel = client
            .as_mut()
            .and_then(|(c, _)| c.call(req, Duration::from_millis(500)).ok())
            .filter(|r| r.status() == Some(CommandStatus::Ok));
        let reply = match via_channel {
            Some(r) => r,
            None => {
                client = None;
                match hubo_ipc::estop::send(instance, Duration::from_millis(500)) {
                    Ok(e) => CommandReply::new(
                        req.id,
                        CommandStatus::Ok,
                        &format!(
                            "e-stop engaged in cycle {} through the bridge's out-of-band socket",
                            e.cycle
                        ),
                    ),
                    Err(e) => CommandReply::new(
                        req.id,
                        CommandStatus::Refused,
                        &format!("e-stop did not get through the bridge: {e}"),
                    ),
                }
            }
        };
        reply_to(&q, &reply);
    }
}

/// A remote client's reference sender, when it was last heard, what its link lost.
struct Client {
    sender: hubo_ipc::RefSender,
    last: Instant,
    refs: GapCounter,
}

/// The bridge's ports on hubod's shared memory (one thread owns them).
struct Ports {
    state: hubo_ipc::StateReader,
    stability: Option<hubo_ipc::StabilityReader>,
    /// The last stability result passed on.
    stability_seq: u64,
    commands: hubo_ipc::CommandClient,
    /// A reference sender per remote client.
    senders: HashMap<u64, Client>,
    last_state: Instant,
    endpoint: Endpoint,
}

impl Ports {
    fn open(instance: &Instance) -> Result<Self> {
        let endpoint = Endpoint::new(instance, &format!("bridge-{}", std::process::id()))?;
        let state = endpoint.state_reader()?;
        let commands = endpoint.command_client()?;
        let stability = endpoint.stability_reader().ok();
        Ok(Self {
            state,
            stability,
            stability_seq: 0,
            commands,
            senders: HashMap::new(),
            last_state: Instant::now(),
            endpoint,
        })
    }

    /// Passes a remote reference on as a stream from its client's own sender; false if dropped
    /// (too many clients, or no sender could be opened).
    fn forward(&mut self, r: RemoteRef) -> bool {
        let mut frame = r.frame;
        // Over the network every reference is a stream: a dropped link holds its joints.
        frame.kind = RefKind::Stream as u32;
        // Lock-step is for local controllers only.
        frame.lockstep_token = 0;
        frame.answers_seq = 0;
        if !self.senders.contains_key(&r.client) {
            if self.senders.len() >= MAX_REMOTE_CLIENTS {
                return false;
            }
            match self.endpoint.ref_sender() {
                Ok(sender) => {
                    let client = Client {
                        sender,
                        last: Instant::now(),
                        refs: GapCounter::default(),
                    };
                    self.senders.insert(r.client, client);
                }
                Err(e) => {
                    tracing::warn!("a reference sender for a remote client: {e}");
                    return false;
                }
            }
        }
        let Some(client) = self.senders.get_mut(&r.client) else {
            return false;
        };
        client.last = Instant::now();
        client.refs.saw(r.frame.header.seq);
        client.sender.send(&frame).is_ok()
    }

    fn forget_idle(&mut self, idle: Duration) {
        self.senders.retain(|_, c| c.last.elapsed() < idle);
    }

    /// Each remote client's link as the bridge sees it.
    fn clients_json(&self) -> serde_json::Value {
        let mut v: Vec<_> = self
            .senders
            .iter()
            .map(|(id, c)| {
                json!({
                    "client": format!("{id:016x}"),
                    "refs": c.refs.stats.received,
                    "refs_missed": c.refs.stats.missed,
                    "drop_rate": c.refs.stats.drop_rate(),
                    "silent_s": c.last.elapsed().as_secs_f64(),
                })
            })
            .collect();
        v.sort_by(|a, b| a["client"].as_str().cmp(&b["client"].as_str()));
        serde_json::Value::Array(v)
    }

    fn command(&mut self, q: &zenoh::query::Query, timeout: Duration) -> CommandReply {
        let Some(req) = q
            .payload()
            .and_then(|p| from_bytes::<CommandRequest>(&p.to_bytes()))
        else {
            return CommandReply::new(0, CommandStatus::Invalid, "not a CommandRequest");
        };
        if req.code == CommandCode::Lockstep as u32 {
            return CommandReply::new(
                req.id,
                CommandStatus::Refused,
                "lock-step is for controllers on hubod's machine, not over the network",
            );
        }
        match self.commands.call(req, timeout) {
            Ok(r) => r,
            Err(e) => CommandReply::new(
                req.id,
                CommandStatus::Refused,
                &format!("hubod did not answer the bridge: {e}"),
            ),
        }
    }
}
