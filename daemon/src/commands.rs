//! Commands reach the loop through a relay: a normal thread owns the iceoryx2 command server
//! (request-response allocates per request in iceoryx2 0.10, which the loop must not do) and
//! passes each request to the loop through a bounded lock-free queue; the loop answers through
//! another. A client therefore waits at most about one cycle for its reply.

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use anyhow::{Context, Result};
use crossbeam::queue::ArrayQueue;
use hubo_ipc::Endpoint;
use hubo_ipc::channels::Instance;
use hubo_ipc::wire::{CommandReply, CommandRequest, CommandStatus};

const QUEUE: usize = 16;
/// How long the relay waits for the loop before answering "busy".
const LOOP_TIMEOUT: Duration = Duration::from_secs(1);

/// The loop's end of the relay.
pub struct CommandInbox {
    requests: Arc<ArrayQueue<CommandRequest>>,
    replies: Arc<ArrayQueue<CommandReply>>,
}

impl CommandInbox {
    /// Answers at most `limit` waiting requests with `handle`. Real-time safe.
    pub fn serve(&self, limit: usize, mut handle: impl FnMut(&CommandRequest) -> CommandReply) {
        for _ in 0..limit {
            let Some(req) = self.requests.pop() else { return };
            let mut reply = handle(&req);
            // The relay matches replies by its own token, carried in header.seq.
            reply.header.seq = req.header.seq;
            let _ = self.replies.push(reply);
        }
    }
}

/// The relay thread; stops when dropped.
pub struct CommandRelay {
    stop: Arc<AtomicBool>,
    thread: Option<JoinHandle<()>>,
}

impl Drop for CommandRelay {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

/// Starts the relay thread with its own iceoryx2 node serving `<instance>/cmd`; returns once the
/// service exists.
pub fn start(instance: &Instance) -> Result<(CommandRelay, CommandInbox)> {
    let requests = Arc::new(ArrayQueue::new(QUEUE));
    let replies = Arc::new(ArrayQueue::new(QUEUE));
    let inbox = CommandInbox { requests: requests.clone(), replies: replies.clone() };
    let stop = Arc::new(AtomicBool::new(false));
    let (ready_tx, ready_rx) = std::sync::mpsc::channel::<Result<(), String>>();
    let thread = std::thread::Builder::new().name("hubod-cmd".into()).spawn({
        let (instance, stop) = (instance.clone(), stop.clone());
        move || {
            let server = Endpoint::new(&instance, "hubod-cmd").and_then(|ep| ep.command_server().map(|s| (ep, s)));
            let (_ep, server) = match server {
                Ok(s) => {
                    let _ = ready_tx.send(Ok(()));
                    s
                }
                Err(e) => {
                    let _ = ready_tx.send(Err(e.to_string()));
                    return;
                }
            };
            let mut token = 0u64;
            while !stop.load(Ordering::Relaxed) {
                server.serve(1, |req| {
                    token += 1;
                    let mut forwarded = *req;
                    forwarded.header.seq = token;
                    relay_one(&requests, &replies, forwarded, token, req.id)
                });
                std::thread::sleep(Duration::from_millis(1));
            }
        }
    })?;
    ready_rx.recv().context("command relay thread died")?.map_err(anyhow::Error::msg)?;
    Ok((CommandRelay { stop, thread: Some(thread) }, inbox))
}

fn relay_one(
    requests: &ArrayQueue<CommandRequest>,
    replies: &ArrayQueue<CommandReply>,
    req: CommandRequest,
    token: u64,
    client_id: u64,
) -> CommandReply {
    if requests.push(req).is_err() {
        return CommandReply::new(client_id, CommandStatus::Refused, "hubod is busy: too many commands waiting; try again");
    }
    let deadline = Instant::now() + LOOP_TIMEOUT;
    while Instant::now() < deadline {
        while let Some(mut r) = replies.pop() {
            if r.header.seq == token {
                r.id = client_id;
                return r;
            }
            // A reply to a request that timed out earlier: nobody waits for it any more.
        }
        std::thread::sleep(Duration::from_micros(200));
    }
    CommandReply::new(client_id, CommandStatus::Refused, "hubod's loop did not answer within 1 s")
}
