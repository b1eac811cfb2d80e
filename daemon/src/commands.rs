//! Commands reach the loop through a relay: a normal thread owns the iceoryx2 command server
//! (request-response allocates per request in iceoryx2 0.10, which the loop must not do) and
//! passes each request to the loop through a bounded lock-free queue; the loop answers through
//! another. A client therefore waits at most about one cycle for its reply.

use std::sync::Arc;
use std::time::{Duration, Instant};

use anyhow::Result;
use crossbeam::queue::ArrayQueue;
use hubo_ipc::Endpoint;
use hubo_ipc::channels::Instance;
use hubo_ipc::wire::{CommandReply, CommandRequest, CommandStatus};

use crate::worker::Worker;

const QUEUE: usize = 16;

/// The loop's end of the relay.
pub struct CommandInbox {
    requests: Arc<ArrayQueue<CommandRequest>>,
    replies: Arc<ArrayQueue<CommandReply>>,
}

impl CommandInbox {
    /// Answers at most `limit` waiting requests with `handle`. Real-time safe.
    pub fn serve(&self, limit: usize, mut handle: impl FnMut(&CommandRequest) -> CommandReply) {
        for _ in 0..limit {
            let Some(req) = self.requests.pop() else {
                return;
            };
            let mut reply = handle(&req);
            // The relay matches replies by its own token, carried in header.seq.
            reply.header.seq = req.header.seq;
            let _ = self.replies.push(reply);
        }
    }
}

/// Starts the relay thread with its own iceoryx2 node serving `<instance>/cmd`; returns once the
/// service exists. A request the loop has not answered within `timeout` is refused as unanswered.
/// The relay stops when the worker is dropped.
pub fn start(instance: &Instance, timeout: Duration) -> Result<(Worker, CommandInbox)> {
    let requests = Arc::new(ArrayQueue::new(QUEUE));
    let replies = Arc::new(ArrayQueue::new(QUEUE));
    let inbox = CommandInbox {
        requests: requests.clone(),
        replies: replies.clone(),
    };
    let setup = {
        let instance = instance.clone();
        move || {
            let ep = Endpoint::new(&instance, "hubod-cmd").map_err(|e| e.to_string())?;
            let server = ep.command_server().map_err(|e| e.to_string())?;
            Ok((ep, server, 0u64))
        }
    };
    let step = move |(_ep, server, token): &mut (Endpoint, hubo_ipc::CommandServer, u64)| {
        server.serve(1, |req| {
            *token += 1;
            let mut forwarded = *req;
            forwarded.header.seq = *token;
            relay_one(&requests, &replies, forwarded, *token, req.id, timeout)
        });
    };
    // Requests are polled every millisecond: replies come at the loop rate anyway.
    let (worker, _) = Worker::spawn("hubod-cmd", Duration::from_millis(1), setup, step)?;
    Ok((worker, inbox))
}

fn relay_one(
    requests: &ArrayQueue<CommandRequest>,
    replies: &ArrayQueue<CommandReply>,
    req: CommandRequest,
    token: u64,
    client_id: u64,
    timeout: Duration,
) -> CommandReply {
    if requests.push(req).is_err() {
        return CommandReply::new(
            client_id,
            CommandStatus::Refused,
            "hubod is busy: too many commands waiting; try again",
        );
    }
    let deadline = Instant::now() + timeout;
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
    // Not the loop: formatting may allocate here.
    CommandReply::new(
        client_id,
        CommandStatus::Refused,
        &format!(
            "hubod's loop did not answer within {} s (command_timeout_s)",
            timeout.as_secs_f64()
        ),
    )
}
