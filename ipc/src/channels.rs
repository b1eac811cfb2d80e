//! The channels, on iceoryx2 shared memory, and typed ends for each side.
//!
//! | service              | pattern                     | sides                         |
//! |----------------------|-----------------------------|-------------------------------|
//! | `<instance>/state`       | publish-subscribe, latest value (buffer 1, history 1) | hubod → many |
//! | `<instance>/state/event` | event: one notification per state frame | hubod → many |
//! | `<instance>/ref`         | publish-subscribe, several publishers, masked frames | clients → hubod |
//! | `<instance>/cmd`         | request-response, one reply per request | clients → hubod |
//! | `<instance>/traj`        | request-response: trajectories to run, check or cancel | clients → hubod |
//! | `<instance>/scene`       | publish-subscribe, latest value, one frame at start | hubod → many |
//! | `<instance>/board_params` | publish-subscribe, latest value: the boards' parameters (CAN) | hubod → many |
//! | `<instance>/stability`   | publish-subscribe, latest value | hubo-stability → many |
//! | `<instance>/stability/event` | event: one notification per result | hubo-stability → many |
//!
//! hubod creates every service but the stability ones, which hubo-stability creates; clients
//! only open them, so "the service does not exist" means "no hubod (hubo-stability) runs on
//! this instance" and is reported as [`IpcError::NoDaemon`] ([`IpcError::NoStability`]). Each service
//! carries the attribute `hubo.wire_version`; a client of another version is refused with
//! [`IpcError::WireMismatch`] instead of reading garbage.

use core::time::Duration;

use iceoryx2::identifiers::UniqueNodeId as NodeId;
use iceoryx2::node::{NodeState, NodeView};
use iceoryx2::port::subscriber::SubscriberCreateError;
use iceoryx2::port::update_connections::UpdateConnections;
use iceoryx2::prelude::*;
use iceoryx2::service::attribute::AttributeVerifier;
use iceoryx2::service::port_factory::client::ClientCreateError;

use crate::wire::{
    BoardParamsFrame, CommandReply, CommandRequest, Header, RefFrame, SceneFrame, StabilityFrame,
    StateFrame, TrajRequest, WIRE_VERSION, WireMismatch,
};

/// The iceoryx2 service flavour every hubo-rs channel uses: inter-process shared memory, all of
/// it inside the group-only directory of [`crate::access`].
pub type Transport = crate::access::Service;

/// Environment variable that selects the instance when no `--instance` is given.
pub const INSTANCE_ENV: &str = "HUBO_INSTANCE";
/// Default instance name.
pub const DEFAULT_INSTANCE: &str = "hubo";
/// The most reference publishers hubod can be set to admit (its control core tracks this many
/// sources); hubod's `channels.max_ref_senders` picks how many it does.
pub const MAX_REF_PUBLISHERS: usize = 64;
/// Frames hubod's reference subscriber keeps per publisher between two cycles (newest win).
pub const REF_BUFFER_PER_PUBLISHER: usize = 4;
/// Readers of the stability channel at once.
pub const MAX_STABILITY_READERS: usize = 32;

const WIRE_VERSION_KEY: &str = "hubo.wire_version";

/// Errors of setting up or using a channel.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum IpcError {
    /// Nothing serves this instance.
    #[error(
        "no hubod is running on instance '{instance}' (service '{service}' does not exist); \
         start it with `hubod` (or pick another instance with --instance / HUBO_INSTANCE)"
    )]
    NoDaemon {
        /// The instance asked for.
        instance: String,
        /// The service that is missing.
        service: String,
    },
    /// No stability process serves this instance.
    #[error(
        "no hubo-stability is running on instance '{instance}' (service '{service}' does not exist); \
         start it with `hubo-stability`"
    )]
    NoStability {
        /// The instance asked for.
        instance: String,
        /// The service that is missing.
        service: String,
    },
    /// The service exists but speaks another wire format.
    #[error(
        "service '{service}' speaks another wire format than this program (wire version {WIRE_VERSION}); \
         rebuild hubod and its clients from the same source"
    )]
    WireMismatch {
        /// The service.
        service: String,
    },
    /// A frame from a peer with another wire version.
    #[error("{0}")]
    Frame(#[from] WireMismatch),
    /// The process may not open the shared memory.
    #[error(
        "permission denied opening '{service}': hubod's shared memory belongs to another user or group; \
         join the hubo group (the group of {dir})",
        dir = crate::access::ipc_dir().display()
    )]
    PermissionDenied {
        /// The service.
        service: String,
    },
    /// The process may not enter the shared-memory directory.
    #[error(
        "permission denied: join the hubo group — hubod's shared memory in {dir} is for its owner and \
         the group '{group}' only (`sudo usermod -aG {group} $USER`, then log in again)"
    )]
    NotInGroup {
        /// The directory.
        dir: String,
        /// Its group.
        group: String,
    },
    /// The shared-memory directory cannot be used.
    #[error("shared-memory directory {dir}: {reason}")]
    IpcDir {
        /// The directory.
        dir: String,
        /// Why not.
        reason: String,
    },
    /// Another hubod already serves this instance.
    #[error("another hubod is already running on instance '{0}' (stop it, or use --instance)")]
    AlreadyRunning(String),
    /// An invalid instance name.
    #[error("invalid instance name '{0}': use 1-32 letters, digits, '_' or '-'")]
    BadInstance(String),
    /// Any other iceoryx2 failure.
    #[error("{what}: {detail}")]
    Transport {
        /// What was being done.
        what: &'static str,
        /// iceoryx2's error.
        detail: String,
    },
    /// No reply within the timeout.
    #[error("no reply from hubod within {0:?}")]
    Timeout(Duration),
    /// Every slot of a channel is taken by other ports.
    #[error(
        "channel '{service}' is full: {in_use} of {max} {ports} are taken (its limit); held by \
         {holders}. Close some of them (or stop those processes)"
    )]
    ChannelFull {
        /// The service.
        service: String,
        /// What is counted: "clients", "publishers", "subscribers".
        ports: &'static str,
        /// How many ports the service has.
        in_use: usize,
        /// Its limit.
        max: usize,
        /// Who holds them: "pid 123 (hubo, node cmd-123) ×2, ...".
        holders: String,
    },
}

/// The node of every port `list` visits (iceoryx2 lists ports through a callback).
fn nodes_of<D>(
    list: impl FnOnce(&mut dyn FnMut(&D) -> CallbackProgression),
    node: impl Fn(&D) -> NodeId,
) -> Vec<NodeId> {
    let mut nodes = Vec::new();
    list(&mut |d| {
        nodes.push(node(d));
        CallbackProgression::Continue
    });
    nodes
}

/// "pid 123 (hubo, node cmd-123) ×2, pid 456 ×14": the processes behind `nodes`, most ports first.
fn holders(config: &iceoryx2::config::Config, nodes: &[NodeId]) -> String {
    let mut counts: Vec<(u128, usize)> = Vec::new();
    for n in nodes {
        match counts.iter_mut().find(|(id, _)| *id == n.value()) {
            Some((_, c)) => *c += 1,
            None => counts.push((n.value(), 1)),
        }
    }
    counts.sort_by_key(|c| std::cmp::Reverse(c.1));
    let names = live_nodes(config);
    let parts: Vec<String> = counts
        .iter()
        .map(|(id, c)| {
            let who = names
                .iter()
                .find(|(n, _)| n == id)
                .map_or("a process this one cannot see", |(_, s)| s.as_str());
            if *c > 1 {
                format!("{who} ×{c}")
            } else {
                who.to_owned()
            }
        })
        .collect();
    if parts.is_empty() {
        "nobody it can see".into()
    } else {
        parts.join(", ")
    }
}

/// Every node in `config`'s directory whose process lives, by id, with who it is: "pid 12
/// (hubo, node hubo/read-12)". A node iceoryx2 cannot read as alive or dead counts if its
/// process is alive.
fn live_nodes(config: &iceoryx2::config::Config) -> Vec<(u128, String)> {
    let mut live = Vec::new();
    let _ = Node::<Transport>::list(config, |state| {
        match &state {
            NodeState::Alive(v) => live.push((
                v.id().value(),
                match (v.details(), v.id().pid::<Transport>()) {
                    (Some(d), _) => {
                        format!(
                            "pid {} ({}, node {})",
                            d.process_id(),
                            d.executable(),
                            d.name()
                        )
                    }
                    (None, Ok(pid)) => format!("pid {pid}"),
                    (None, Err(_)) => format!("node {}", v.id()),
                },
            )),
            NodeState::Dead(_) => {}
            NodeState::Inaccessible(id) | NodeState::Undefined(id) => {
                if let Ok(pid) = id.pid::<Transport>()
                    && std::path::Path::new(&format!("/proc/{pid}")).exists()
                {
                    live.push((id.value(), format!("pid {pid}")));
                }
            }
        }
        CallbackProgression::Continue
    });
    live
}

fn transport(what: &'static str) -> impl FnOnce(&dyn core::fmt::Debug) -> IpcError {
    move |e| IpcError::Transport {
        what,
        detail: format!("{e:?}"),
    }
}

/// CLOCK_MONOTONIC now, ns. The daemon's stamps use the same clock, so ages can be compared.
pub fn monotonic_ns() -> u64 {
    let mut ts = libc::timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    // SAFETY: `ts` is a valid out-pointer; CLOCK_MONOTONIC always exists on Linux.
    unsafe { libc::clock_gettime(libc::CLOCK_MONOTONIC, &mut ts) };
    ts.tv_sec as u64 * 1_000_000_000 + ts.tv_nsec as u64
}

/// Which hubod a program talks to. Every service name starts with the instance name, so two
/// daemons with different instances never see each other.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Instance(String);

impl Instance {
    /// A validated instance name.
    pub fn new(name: &str) -> Result<Self, IpcError> {
        let ok = !name.is_empty()
            && name.len() <= 32
            && name
                .bytes()
                .all(|b| b.is_ascii_alphanumeric() || b == b'_' || b == b'-');
        if ok {
            Ok(Self(name.to_owned()))
        } else {
            Err(IpcError::BadInstance(name.to_owned()))
        }
    }

    /// `name` if given, else `$HUBO_INSTANCE`, else `hubo`.
    pub fn resolve(name: Option<&str>) -> Result<Self, IpcError> {
        match name {
            Some(n) => Self::new(n),
            None => match std::env::var(INSTANCE_ENV) {
                Ok(n) if !n.is_empty() => Self::new(&n),
                _ => Self::new(DEFAULT_INSTANCE),
            },
        }
    }

    /// The instance name.
    pub fn name(&self) -> &str {
        &self.0
    }

    /// Full name of one of this instance's services.
    pub fn service(&self, suffix: &str) -> String {
        format!("{}/{suffix}", self.0)
    }
}

/// What [`clear_leftovers`] found.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Leftovers {
    /// No live process was in the instance's directory: this many files were removed.
    Removed(usize),
    /// Live processes are in it (named: "pid 12 (hubo, node hubo/read-12), ..."): kept.
    InUse(String),
}

/// For hubod, before it joins an instance: if no live process has a node in the instance's
/// directory, removes everything in it — what dead processes left, however damaged (a version
/// mismatch, a scribbled segment) — so the channels are made new. Otherwise keeps it and names
/// who is in it. A node directory iceoryx2 cannot even list counts as nobody's.
pub fn clear_leftovers(instance: &Instance) -> Result<Leftovers, IpcError> {
    let dir = crate::access::instance_dir(instance);
    if !dir.exists() {
        return Ok(Leftovers::Removed(0));
    }
    let io = |e: std::io::Error| IpcError::IpcDir {
        dir: dir.display().to_string(),
        reason: e.to_string(),
    };
    let config = node_config(&dir)?;
    let live: Vec<String> = live_nodes(&config)
        .into_iter()
        .map(|(_, who)| who)
        .collect();
    if !live.is_empty() {
        return Ok(Leftovers::InUse(live.join(", ")));
    }
    let files = count_files(&dir);
    std::fs::remove_dir_all(&dir).map_err(io)?;
    Ok(Leftovers::Removed(files))
}

fn count_files(dir: &std::path::Path) -> usize {
    std::fs::read_dir(dir).map_or(0, |entries| {
        entries
            .flatten()
            .map(|e| match e.file_type() {
                Ok(t) if t.is_dir() => count_files(&e.path()),
                _ => 1,
            })
            .sum()
    })
}

/// One process's connection to iceoryx2, for one instance.
pub struct Endpoint {
    node: Node<Transport>,
    instance: Instance,
    config: Config,
}

/// iceoryx2's configuration with its root in `dir` (every hubo-rs node uses it, with
/// [`Transport`]).
pub fn node_config(dir: &std::path::Path) -> Result<Config, IpcError> {
    use std::os::unix::ffi::OsStrExt;
    let bad = |what: &str| IpcError::IpcDir {
        dir: dir.display().to_string(),
        reason: what.to_owned(),
    };
    let mut root = dir.as_os_str().as_bytes().to_vec();
    root.push(b'/');
    let path = iceoryx2::prelude::Path::new(&root)
        .map_err(|_| bad("not a usable path (absolute, at most 255 bytes)"))?;
    let mut config = Config::default();
    config.global.set_root_path(&path);
    Ok(config)
}

impl Endpoint {
    /// Joins the shared-memory world as a node called `<instance>/<role>`. iceoryx2's own signal
    /// handlers are disabled: programs handle SIGINT/SIGTERM themselves.
    pub fn new(instance: &Instance, role: &str) -> Result<Self, IpcError> {
        // iceoryx2 logs to stderr itself; our errors say the same in words. IOX2_LOG_LEVEL=Debug
        // brings its messages back.
        static QUIET: std::sync::Once = std::sync::Once::new();
        QUIET.call_once(|| {
            iceoryx2::prelude::set_log_level_from_env_or(iceoryx2::prelude::LogLevel::Fatal)
        });
        let name = instance.service(role);
        let dir = crate::access::ipc_dir();
        let mine = crate::access::instance_dir(instance);
        if !crate::access::check_dir(&dir)? || !mine.is_dir() {
            // hubod makes the directory: none means no hubod has run since boot.
            return Err(IpcError::NoDaemon {
                instance: instance.name().to_owned(),
                service: format!("{} (no {})", instance.service("state"), dir.display()),
            });
        }
        let config = node_config(&mine)?;
        let node = NodeBuilder::new()
            .config(&config)
            .name(
                &name
                    .as_str()
                    .try_into()
                    .map_err(|e| transport("node name")(&e))?,
            )
            .signal_handling_mode(SignalHandlingMode::Disabled)
            .create::<Transport>()
            .map_err(|e| match e {
                iceoryx2::node::NodeCreationFailure::InsufficientPermissions => {
                    IpcError::PermissionDenied {
                        service: name.clone(),
                    }
                }
                e => transport("creating iceoryx2 node")(&e),
            })?;
        Ok(Self {
            node,
            instance: instance.clone(),
            config,
        })
    }

    /// The instance.
    pub fn instance(&self) -> &Instance {
        &self.instance
    }

    /// Removes what dead processes left in shared memory (a daemon killed with SIGKILL, say).
    /// Returns how many dead nodes were cleaned.
    pub fn clean_dead_nodes(&self) -> usize {
        let mut cleaned = 0;
        let _ = Node::<Transport>::list(&self.config, |state| {
            if let NodeState::Dead(dead) = state
                && dead.try_remove_stale_resources().is_ok()
            {
                cleaned += 1;
            }
            CallbackProgression::Continue
        });
        cleaned
    }

    fn service_name(&self, suffix: &str) -> Result<(String, ServiceName), IpcError> {
        let full = self.instance.service(suffix);
        let name = full
            .as_str()
            .try_into()
            .map_err(|e| transport("service name")(&e))?;
        Ok((full, name))
    }

    fn full(&self, service: String, ports: &'static str, max: usize, nodes: &[NodeId]) -> IpcError {
        IpcError::ChannelFull {
            service,
            ports,
            in_use: nodes.len(),
            max,
            holders: holders(&self.config, nodes),
        }
    }

    fn open_error(&self, service: String, e: &dyn core::fmt::Debug) -> IpcError {
        // iceoryx2's open errors are one enum per pattern; their variant names say the same.
        let text = format!("{e:?}");
        if text.contains("DoesNotExist") {
            IpcError::NoDaemon {
                instance: self.instance.name().to_owned(),
                service,
            }
        } else if text.contains("IncompatibleTypes") || text.contains("IncompatibleAttributes") {
            IpcError::WireMismatch { service }
        } else if text.contains("InsufficientPermissions") {
            IpcError::PermissionDenied { service }
        } else {
            IpcError::Transport {
                what: "opening service",
                detail: format!("{service}: {text}"),
            }
        }
    }

    fn version_req() -> AttributeVerifier {
        AttributeVerifier::new()
            .require(
                &WIRE_VERSION_KEY
                    .try_into()
                    .expect("the key is a short constant"),
                &WIRE_VERSION
                    .to_string()
                    .as_str()
                    .try_into()
                    .expect("a number fits an attribute value"),
            )
            .expect("one attribute fits")
    }

    // ----- daemon side ---------------------------------------------------------------------

    /// hubod's end of `<instance>/state`: publishes a frame and wakes waiting readers.
    pub fn state_publisher(&self, max_readers: usize) -> Result<StatePublisher, IpcError> {
        self.latest_publisher("state", max_readers, || {
            IpcError::AlreadyRunning(self.instance.name().to_owned())
        })
    }

    /// A latest-value channel's one publisher (and its wake-up event); `taken` is the error when
    /// another process already publishes.
    fn latest_publisher<T: Framed>(
        &self,
        suffix: &str,
        max_readers: usize,
        taken: impl FnOnce() -> IpcError,
    ) -> Result<LatestPublisher<T>, IpcError> {
        let (full, name) = self.service_name(suffix)?;
        let ps = self
            .node
            .service_builder(&name)
            .publish_subscribe::<T>()
            .subscriber_max_buffer_size(1)
            .history_size(1)
            .enable_safe_overflow(true)
            .max_publishers(1)
            .max_subscribers(max_readers)
            .open_or_create_with_attributes(&Self::version_req())
            .map_err(|e| self.open_error(full.clone(), &e))?;
        let publisher = ps.publisher_builder().create().map_err(|e| match e {
            iceoryx2::port::publisher::PublisherCreateError::ExceedsMaxSupportedPublishers => {
                taken()
            }
            e => transport("publisher")(&e),
        })?;
        let (full_ev, ev_name) = self.service_name(&format!("{suffix}/event"))?;
        let ev = self
            .node
            .service_builder(&ev_name)
            .event()
            .max_listeners(max_readers)
            .open_or_create_with_attributes(&Self::version_req())
            .map_err(|e| self.open_error(full_ev, &e))?;
        let notifier = ev
            .notifier_builder()
            .create()
            .map_err(|e| transport("notifier")(&e))?;
        Ok(LatestPublisher {
            publisher,
            notifier,
            _ps: ps,
            _ev: ev,
        })
    }

    /// hubod's end of `<instance>/scene`: the scene it runs, published once and kept as the
    /// channel's history for every reader that comes later.
    pub fn scene_publisher(&self, max_readers: usize) -> Result<ScenePublisher, IpcError> {
        self.latest_publisher("scene", max_readers, || {
            IpcError::AlreadyRunning(self.instance.name().to_owned())
        })
    }

    /// hubod's end of `<instance>/board_params`: the CAN boards' parameters, kept as the
    /// channel's history for readers that come later.
    pub fn board_params_publisher(
        &self,
        max_readers: usize,
    ) -> Result<BoardParamsPublisher, IpcError> {
        self.latest_publisher("board_params", max_readers, || {
            IpcError::AlreadyRunning(self.instance.name().to_owned())
        })
    }

    /// hubod's end of `<instance>/ref`: receives masked frames from every client.
    pub fn ref_receiver(&self, max_senders: usize) -> Result<RefReceiver, IpcError> {
        let (full, name) = self.service_name("ref")?;
        let ps = self
            .node
            .service_builder(&name)
            .publish_subscribe::<RefFrame>()
            .subscriber_max_buffer_size(REF_BUFFER_PER_PUBLISHER)
            .history_size(0)
            .enable_safe_overflow(true)
            .max_publishers(max_senders.min(MAX_REF_PUBLISHERS))
            .max_subscribers(2)
            .open_or_create_with_attributes(&Self::version_req())
            .map_err(|e| self.open_error(full, &e))?;
        let subscriber = ps
            .subscriber_builder()
            .buffer_size(REF_BUFFER_PER_PUBLISHER)
            .create()
            .map_err(|e| transport("ref subscriber")(&e))?;
        Ok(RefReceiver {
            subscriber,
            _ps: ps,
        })
    }

    /// hubod's end of `<instance>/cmd`.
    pub fn command_server(&self, max_clients: usize) -> Result<CommandServer, IpcError> {
        self.request_server("cmd", max_clients)
    }

    /// hubod's end of `<instance>/traj`.
    pub fn traj_server(&self, max_clients: usize) -> Result<TrajServer, IpcError> {
        self.request_server("traj", max_clients)
    }

    fn request_server<Q: Request>(
        &self,
        suffix: &str,
        max_clients: usize,
    ) -> Result<RequestServer<Q>, IpcError> {
        let (full, name) = self.service_name(suffix)?;
        let rr = self
            .node
            .service_builder(&name)
            .request_response::<Q, CommandReply>()
            .max_servers(1)
            .max_clients(max_clients)
            .max_active_requests_per_client(2)
            .open_or_create_with_attributes(&Self::version_req())
            .map_err(|e| self.open_error(full, &e))?;
        let server = rr
            .server_builder()
            .create()
            .map_err(|e| transport("request server")(&e))?;
        Ok(RequestServer { server, _rr: rr })
    }

    // ----- stability process side -----------------------------------------------------------

    /// hubo-stability's end of `<instance>/stability`.
    pub fn stability_publisher(&self) -> Result<StabilityPublisher, IpcError> {
        self.latest_publisher("stability", MAX_STABILITY_READERS, || IpcError::Transport {
            what: "stability publisher",
            detail: format!(
                "another hubo-stability already publishes on instance '{}'",
                self.instance.name()
            ),
        })
    }

    /// A reader of `<instance>/stability`.
    pub fn stability_reader(&self) -> Result<StabilityReader, IpcError> {
        self.latest_reader("stability").map_err(|e| match e {
            IpcError::NoDaemon { instance, service } => IpcError::NoStability { instance, service },
            e => e,
        })
    }

    fn latest_reader<T: Framed>(&self, suffix: &str) -> Result<LatestReader<T>, IpcError> {
        let (full, name) = self.service_name(suffix)?;
        let ps = self
            .node
            .service_builder(&name)
            .publish_subscribe::<T>()
            .open_with_attributes(&Self::version_req())
            .map_err(|e| self.open_error(full.clone(), &e))?;
        let subscriber = ps
            .subscriber_builder()
            .buffer_size(1)
            .create()
            .map_err(|e| match e {
                SubscriberCreateError::ExceedsMaxSupportedSubscribers => {
                    let nodes =
                        nodes_of(|f| ps.dynamic_config().list_subscribers(f), |p| p.node_id);
                    let max = ps.static_config().max_subscribers();
                    self.full(full.clone(), "subscribers", max, &nodes)
                }
                e => transport("subscriber")(&e),
            })?;
        let (full_ev, ev_name) = self.service_name(&format!("{suffix}/event"))?;
        let ev = self
            .node
            .service_builder(&ev_name)
            .event()
            .open_with_attributes(&Self::version_req())
            .map_err(|e| self.open_error(full_ev, &e))?;
        let listener = ev
            .listener_builder()
            .create()
            .map_err(|e| transport("listener")(&e))?;
        Ok(LatestReader {
            subscriber,
            listener,
            _ps: ps,
            _ev: ev,
        })
    }

    // ----- client side ---------------------------------------------------------------------

    /// A reader of `<instance>/state`.
    pub fn state_reader(&self) -> Result<StateReader, IpcError> {
        self.latest_reader("state")
    }

    /// A reader of `<instance>/scene` (its one frame arrives as the channel's history).
    pub fn scene_reader(&self) -> Result<SceneReader, IpcError> {
        self.latest_reader("scene")
    }

    /// A reader of `<instance>/board_params` (its frame arrives as the channel's history).
    pub fn board_params_reader(&self) -> Result<BoardParamsReader, IpcError> {
        self.latest_reader("board_params")
    }

    /// A sender on `<instance>/ref`.
    pub fn ref_sender(&self) -> Result<RefSender, IpcError> {
        let (full, name) = self.service_name("ref")?;
        let ps = self
            .node
            .service_builder(&name)
            .publish_subscribe::<RefFrame>()
            .open_with_attributes(&Self::version_req())
            .map_err(|e| self.open_error(full.clone(), &e))?;
        let publisher = ps.publisher_builder().create().map_err(|e| match e {
            iceoryx2::port::publisher::PublisherCreateError::ExceedsMaxSupportedPublishers => {
                let nodes = nodes_of(|f| ps.dynamic_config().list_publishers(f), |p| p.node_id);
                self.full(
                    full.clone(),
                    "publishers",
                    ps.static_config().max_publishers(),
                    &nodes,
                )
            }
            e => transport("ref publisher")(&e),
        })?;
        Ok(RefSender {
            publisher,
            seq: 0,
            _ps: ps,
        })
    }

    /// A client of `<instance>/cmd`.
    pub fn command_client(&self) -> Result<CommandClient, IpcError> {
        self.request_client("cmd")
    }

    /// A client of `<instance>/traj`.
    pub fn traj_client(&self) -> Result<TrajClient, IpcError> {
        self.request_client("traj")
    }

    fn request_client<Q: Request>(&self, suffix: &str) -> Result<RequestClient<Q>, IpcError> {
        let (full, name) = self.service_name(suffix)?;
        let rr = self
            .node
            .service_builder(&name)
            .request_response::<Q, CommandReply>()
            .open_with_attributes(&Self::version_req())
            .map_err(|e| self.open_error(full.clone(), &e))?;
        let client = rr.client_builder().create().map_err(|e| match e {
            ClientCreateError::ExceedsMaxSupportedClients => {
                let nodes = nodes_of(|f| rr.dynamic_config().list_clients(f), |p| p.node_id);
                self.full(
                    full.clone(),
                    "clients",
                    rr.static_config().max_clients(),
                    &nodes,
                )
            }
            e => transport("request client")(&e),
        })?;
        // Ids unique across clients too (a trajectory's id shows in every state frame).
        Ok(RequestClient {
            client,
            next_id: (u64::from(std::process::id()) << 32) | 1,
            _rr: rr,
        })
    }
}

/// Failure to hand a frame to shared memory. `Copy` and allocation-free: it is made on the loop.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
#[error("shared-memory send failed")]
pub struct SendFailed;

type PsFactory<T> =
    iceoryx2::service::port_factory::publish_subscribe::PortFactory<Transport, T, ()>;
type EvFactory = iceoryx2::service::port_factory::event::PortFactory<Transport>;
type RrFactory<Q> = iceoryx2::service::port_factory::request_response::PortFactory<
    Transport,
    Q,
    (),
    CommandReply,
    (),
>;

/// A request hubod answers with a [`CommandReply`]: commands and trajectories.
pub trait Request: Copy + core::fmt::Debug + iceoryx2::prelude::ZeroCopySend + 'static {
    /// Gives it its id and a fresh header (the client does, before sending).
    fn stamp(&mut self, id: u64);
    /// Its id.
    fn id(&self) -> u64;
    /// Its header (a relay carries its own token in `seq`).
    fn header_mut(&mut self) -> &mut Header;
}

/// Both requests carry `id` and `header` under those names.
macro_rules! impl_request {
    ($($t:ty),*) => {$(
        impl Request for $t {
            fn stamp(&mut self, id: u64) {
                self.id = id;
                self.header = Header::new(id, monotonic_ns());
            }
            fn id(&self) -> u64 {
                self.id
            }
            fn header_mut(&mut self) -> &mut Header {
                &mut self.header
            }
        }
    )*};
}
impl_request!(CommandRequest, TrajRequest);

/// The one publisher of a latest-value channel (state, stability).
pub struct LatestPublisher<T: Framed> {
    publisher: iceoryx2::port::publisher::Publisher<Transport, T, ()>,
    notifier: iceoryx2::port::notifier::Notifier<Transport>,
    _ps: PsFactory<T>,
    _ev: EvFactory,
}

/// hubod's end of the state channel.
pub type StatePublisher = LatestPublisher<StateFrame>;
/// hubo-stability's end of the stability channel.
pub type StabilityPublisher = LatestPublisher<StabilityFrame>;
/// hubod's end of the scene channel.
pub type ScenePublisher = LatestPublisher<SceneFrame>;
/// hubod's end of the board parameters channel.
pub type BoardParamsPublisher = LatestPublisher<BoardParamsFrame>;

impl<T: Framed> LatestPublisher<T> {
    /// Publishes `frame` as the latest value and wakes every waiting reader. Real-time safe:
    /// copies into a preallocated shared-memory slot.
    pub fn publish(&self, frame: &T) -> Result<(), SendFailed> {
        let sample = self.publisher.loan_uninit().map_err(|_| SendFailed)?;
        sample
            .write_payload(*frame)
            .send()
            .map_err(|_| SendFailed)?;
        self.notifier.notify().map_err(|_| SendFailed)?;
        Ok(())
    }

    /// Connects subscribers that appeared since the last publish (so history reaches them).
    pub fn update_connections(&self) {
        let _ = self.publisher.update_connections();
    }
}

/// Identity of a reference sender, as hubod tells them apart.
pub type SourceId = iceoryx2::identifiers::UniquePublisherId;

/// hubod's end of the reference channel.
pub struct RefReceiver {
    subscriber: iceoryx2::port::subscriber::Subscriber<Transport, RefFrame, ()>,
    _ps: PsFactory<RefFrame>,
}

impl RefReceiver {
    /// Hands every waiting frame, oldest first, to `f` with the identity of its sender; at most
    /// `limit` frames (the loop's work stays bounded). Returns how many were handed.
    pub fn drain(&self, limit: usize, mut f: impl FnMut(SourceId, &RefFrame)) -> usize {
        let mut n = 0;
        while n < limit {
            match self.subscriber.receive() {
                Ok(Some(sample)) => {
                    f(sample.origin(), sample.payload());
                    n += 1;
                }
                _ => break,
            }
        }
        n
    }
}

/// hubod's end of a request channel.
pub struct RequestServer<Q: Request> {
    server: iceoryx2::port::server::Server<Transport, Q, (), CommandReply, ()>,
    _rr: RrFactory<Q>,
}

/// hubod's end of the command channel.
pub type CommandServer = RequestServer<CommandRequest>;
/// hubod's end of the trajectory channel.
pub type TrajServer = RequestServer<TrajRequest>;

/// A request taken by [`RequestServer::take`], to be answered with [`Pending::answer`].
pub struct Pending<Q: Request> {
    active: iceoryx2::active_request::ActiveRequest<Transport, Q, (), CommandReply, ()>,
}

impl<Q: Request> Pending<Q> {
    /// The request.
    pub fn request(&self) -> &Q {
        self.active.payload()
    }

    /// Sends the reply (a client that has gone away gets nothing).
    pub fn answer(self, reply: CommandReply) {
        if let Ok(r) = self.active.loan_uninit() {
            let _ = r.write_payload(reply).send();
        }
    }
}

impl<Q: Request> RequestServer<Q> {
    /// Takes every waiting request, at most `limit`, to answer later. iceoryx2 hands requests
    /// out client by client in a fixed order, so a server that takes one at a time lets a busy
    /// client starve the others; taking all that wait and answering them in turn does not.
    pub fn take(&self, limit: usize) -> Vec<Pending<Q>> {
        let mut out = Vec::new();
        while out.len() < limit {
            match self.server.receive() {
                Ok(Some(active)) => out.push(Pending { active }),
                _ => break,
            }
        }
        out
    }
}

/// A frame with a version header (read by [`LatestReader`]).
pub trait Framed: Copy + core::fmt::Debug + iceoryx2::prelude::ZeroCopySend + 'static {
    /// Its header.
    fn header(&self) -> &Header;
}

impl Framed for StateFrame {
    fn header(&self) -> &Header {
        &self.header
    }
}

impl Framed for StabilityFrame {
    fn header(&self) -> &Header {
        &self.header
    }
}

impl Framed for SceneFrame {
    fn header(&self) -> &Header {
        &self.header
    }
}

impl Framed for BoardParamsFrame {
    fn header(&self) -> &Header {
        &self.header
    }
}

/// A reader of a latest-value channel (state, stability).
pub struct LatestReader<T: Framed> {
    subscriber: iceoryx2::port::subscriber::Subscriber<Transport, T, ()>,
    listener: iceoryx2::port::listener::Listener<Transport>,
    _ps: PsFactory<T>,
    _ev: EvFactory,
}

/// A reader of the state channel.
pub type StateReader = LatestReader<StateFrame>;
/// A reader of the stability channel.
pub type StabilityReader = LatestReader<StabilityFrame>;
/// A reader of the scene channel.
pub type SceneReader = LatestReader<SceneFrame>;
/// A reader of the board parameters channel.
pub type BoardParamsReader = LatestReader<BoardParamsFrame>;

impl<T: Framed> LatestReader<T> {
    /// The newest frame that arrived since the last call, without waiting.
    pub fn latest(&self) -> Result<Option<T>, IpcError> {
        let mut newest = None;
        while let Some(sample) = self
            .subscriber
            .receive()
            .map_err(|e| transport("receiving")(&e))?
        {
            newest = Some(*sample.payload());
        }
        if let Some(f) = &newest {
            f.header().check()?;
        }
        Ok(newest)
    }

    /// Sleeps until a new frame is published or `timeout` passes; returns the newest frame.
    pub fn wait(&self, timeout: Duration) -> Result<Option<T>, IpcError> {
        let deadline = std::time::Instant::now() + timeout;
        loop {
            if let Some(f) = self.latest()? {
                return Ok(Some(f));
            }
            let left = deadline.saturating_duration_since(std::time::Instant::now());
            if left.is_zero() {
                return Ok(None);
            }
            // An event may be left over from a frame already taken: then wait again.
            self.listener
                .timed_wait(|_| {}, left)
                .map_err(|e| transport("waiting")(&e))?;
        }
    }

    /// The channel's history frame (a frame published once, like the scene), waiting up to
    /// `timeout`. It arrives when the publisher next connects readers, with no wake-up event, so
    /// this polls instead of sleeping on the listener.
    pub fn history(&self, timeout: Duration) -> Result<Option<T>, IpcError> {
        let deadline = std::time::Instant::now() + timeout;
        loop {
            if let Some(f) = self.latest()? {
                return Ok(Some(f));
            }
            if std::time::Instant::now() >= deadline {
                return Ok(None);
            }
            std::thread::sleep(Duration::from_millis(2));
        }
    }

    /// The listener, for programs that sleep in their own iceoryx2 WaitSet.
    pub fn listener(&self) -> &iceoryx2::port::listener::Listener<Transport> {
        &self.listener
    }

    /// Drains pending wake-up events (after a WaitSet woke the program).
    pub fn drain_events(&self) {
        let _ = self.listener.try_wait(|_| {});
    }
}

/// A client's sender of reference frames.
pub struct RefSender {
    publisher: iceoryx2::port::publisher::Publisher<Transport, RefFrame, ()>,
    seq: u64,
    _ps: PsFactory<RefFrame>,
}

impl RefSender {
    /// Sends one frame; the header (version, sequence, time) is filled in here.
    pub fn send(&mut self, frame: &RefFrame) -> Result<(), IpcError> {
        self.seq += 1;
        let mut f = *frame;
        f.header = Header::new(self.seq, monotonic_ns());
        self.send_raw(&f)
    }

    /// Sends a frame exactly as given, header included. For tests of hubod's validation.
    pub fn send_raw(&mut self, frame: &RefFrame) -> Result<(), IpcError> {
        let _ = self.publisher.update_connections();
        let sample = self
            .publisher
            .loan_uninit()
            .map_err(|e| transport("loaning ref sample")(&e))?;
        sample
            .write_payload(*frame)
            .send()
            .map_err(|e| transport("sending ref")(&e))?;
        Ok(())
    }
}

/// A client of a request channel.
pub struct RequestClient<Q: Request> {
    client: iceoryx2::port::client::Client<Transport, Q, (), CommandReply, ()>,
    next_id: u64,
    _rr: RrFactory<Q>,
}

/// A client of the command channel.
pub type CommandClient = RequestClient<CommandRequest>;
/// A client of the trajectory channel.
pub type TrajClient = RequestClient<TrajRequest>;

impl<Q: Request> RequestClient<Q> {
    /// Sends `request` (its id and header are filled in) and waits for hubod's reply.
    pub fn call(&mut self, mut request: Q, timeout: Duration) -> Result<CommandReply, IpcError> {
        let id = self.next_id;
        request.stamp(id);
        self.next_id += 1;
        let pending = self
            .client
            .send_copy(request)
            .map_err(|e| transport("sending request")(&e))?;
        let deadline = std::time::Instant::now() + timeout;
        loop {
            if let Some(reply) = pending
                .receive()
                .map_err(|e| transport("receiving reply")(&e))?
            {
                let reply = *reply.payload();
                reply.header.check()?;
                if reply.id == id {
                    return Ok(reply);
                }
            }
            if std::time::Instant::now() >= deadline {
                return Err(IpcError::Timeout(timeout));
            }
            // Replies come at the loop rate (≤ 10 ms); polling at 1 ms costs nothing here.
            std::thread::sleep(Duration::from_millis(1));
        }
    }
}
