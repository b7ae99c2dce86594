//! `pegsim run --foxglove [ADDR]`: the game served live over the Foxglove WebSocket protocol
//! (subprotocol `foxglove.sdk.v1`), with the topics and JSON messages of [`crate::scene`].
//!
//! The view reads ground truth as a monitor does (`pegsim watch`): a subscriber of its own in
//! a thread of its own, which wakes every [`POLL`], drains what arrived and publishes only the
//! newest tick. The world's publisher never waits for it (the truth service overflows safely,
//! dropping the oldest sample for a slow reader), and the WebSocket server drops messages for
//! a client that cannot keep up; so neither a slow viewer nor none at all costs the lockstep
//! anything but the copy into shared memory it makes anyway. At most one tick per [`POLL`] is
//! sent: under `--realtime` at 1× (100 ticks/s) a viewer sees every other tick, unpaced it
//! sees a sample of the game.
//!
//! `/room` and `/robots` are sent again every second, so a viewer that connects mid-game gets
//! the scene (the protocol has no latched topics).

use std::net::SocketAddr;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::Duration;

use pegsim_interfaces::scenario::Scenario;
use pegsim_interfaces::{names, GroundTruth};

use crate::scene::{Message, SceneInfo, SceneStream, TickState, Topic};

/// How often the view looks for new ground truth.
pub const POLL: Duration = Duration::from_millis(10);

/// Why the live view could not start or failed.
#[derive(Debug, thiserror::Error)]
pub enum LiveError {
    /// The WebSocket server could not start (most often: the address is taken).
    #[error("cannot serve Foxglove on {addr}: {reason}")]
    Server {
        /// The address asked for.
        addr: SocketAddr,
        /// What the server said.
        reason: String,
    },
    /// A channel could not be declared.
    #[error("cannot declare Foxglove channel {topic}: {reason}")]
    Channel {
        /// The topic.
        topic: String,
        /// What the SDK said.
        reason: String,
    },
    /// iceoryx2 failed.
    #[error(transparent)]
    Transport(#[from] pegsim_transport::TransportError),
}

/// What the view did, for the run's report.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, serde::Serialize)]
pub struct LiveStats {
    /// Ground-truth samples read.
    pub samples: u64,
    /// Ticks turned into messages.
    pub ticks_sent: u64,
    /// Most clients connected at once (sampled at each tick sent).
    pub max_clients: usize,
}

/// A running live view; [`LiveView::stop`] ends it.
pub struct LiveView {
    addr: SocketAddr,
    stop: Arc<AtomicBool>,
    thread: std::thread::JoinHandle<Result<LiveStats, LiveError>>,
}

impl LiveView {
    /// The address the server listens on (the port is the real one when 0 was asked for).
    pub fn addr(&self) -> SocketAddr {
        self.addr
    }

    /// Stop reading and serving; returns what was done.
    pub fn stop(self) -> Result<LiveStats, LiveError> {
        self.stop.store(true, Ordering::Relaxed);
        self.thread.join().unwrap_or_else(|_| {
            Err(LiveError::Server {
                addr: self.addr,
                reason: "the live view's thread panicked".into(),
            })
        })
    }
}

/// Serve run `run_id` (playing `scenario`) on `addr`. The server is listening when this
/// returns, so a bad address is reported before any game starts.
pub fn start(run_id: &str, scenario: &Scenario, addr: SocketAddr) -> Result<LiveView, LiveError> {
    let context = foxglove::Context::new();
    let server = foxglove::WebSocketServer::new()
        .name(format!("pegsim run {run_id}"))
        .bind(addr.ip().to_string(), addr.port())
        .context(&context)
        .start_blocking()
        .map_err(|e| LiveError::Server {
            addr,
            reason: e.to_string(),
        })?;
    let bound = SocketAddr::new(addr.ip(), server.port());
    let channels = Topic::ALL
        .iter()
        .map(|topic| {
            let schema = topic.schema();
            foxglove::ChannelBuilder::new(topic.name())
                .message_encoding("json")
                .schema(foxglove::Schema::new(
                    schema.name,
                    schema.encoding,
                    schema.text.as_bytes(),
                ))
                .context(&context)
                .build_raw()
                .map_err(|e| LiveError::Channel {
                    topic: topic.name().into_owned(),
                    reason: e.to_string(),
                })
        })
        .collect::<Result<Vec<_>, _>>()?;
    let stop = Arc::new(AtomicBool::new(false));
    let info = SceneInfo::of(scenario);
    let run_id = run_id.to_string();
    // The iceoryx2 node and its subscriber live in the thread (they are not `Send`); the
    // thread says whether they opened before the game may start.
    let (ready_tx, ready_rx) = std::sync::mpsc::channel::<Result<(), LiveError>>();
    let thread = {
        let stop = stop.clone();
        std::thread::Builder::new()
            .name("foxglove".into())
            .spawn(move || {
                // The server and the channels hold the context weakly: it lives as long as
                // this thread.
                let _context = context;
                let opened = pegsim_transport::open_node(
                    &run_id,
                    &format!("foxglove{}", std::process::id()),
                )
                .and_then(|node| {
                    let truth =
                        pegsim_transport::subscriber::<GroundTruth>(&node, &names::truth(&run_id))?;
                    Ok((node, truth))
                });
                let (node, truth) = match opened {
                    Ok(v) => {
                        let _ = ready_tx.send(Ok(()));
                        v
                    }
                    Err(e) => {
                        server.stop().wait_blocking();
                        let _ = ready_tx.send(Err(e.into()));
                        return Ok(LiveStats::default());
                    }
                };
                let mut stream = SceneStream::live(info);
                let mut stats = LiveStats::default();
                let mut newest: Option<GroundTruth> = None;
                let mut last_sent: Option<u64> = None;
                let mut messages: Vec<Message> = Vec::new();
                while !stop.load(Ordering::Relaxed) {
                    truth.drain(|t| {
                        stats.samples += 1;
                        newest = Some(t);
                    })?;
                    if let Some(t) = newest.filter(|t| last_sent.is_none_or(|s| t.tick > s)) {
                        messages.clear();
                        stream.tick(&truth_state(&t), &mut messages);
                        for m in &messages {
                            channels[m.topic.index()].log_with_meta(
                                &m.data,
                                foxglove::PartialMetadata::with_log_time(m.log_time_ns),
                            );
                        }
                        last_sent = Some(t.tick);
                        stats.ticks_sent += 1;
                        stats.max_clients = stats.max_clients.max(server.client_count());
                    }
                    // iceoryx2's node wait also ends on SIGINT/SIGTERM.
                    if node.wait(POLL).is_err() {
                        break;
                    }
                }
                server.stop().wait_blocking();
                Ok(stats)
            })
            .map_err(|e| LiveError::Server {
                addr,
                reason: format!("cannot start the live view's thread: {e}"),
            })?
    };
    match ready_rx.recv() {
        Ok(Ok(())) => {}
        Ok(Err(e)) => {
            let _ = thread.join();
            return Err(e);
        }
        Err(_) => {
            return Err(LiveError::Server {
                addr,
                reason: "the live view's thread ended before it was ready".into(),
            })
        }
    }
    Ok(LiveView {
        addr: bound,
        stop,
        thread,
    })
}

/// The scene state of a ground-truth sample.
pub fn truth_state(t: &GroundTruth) -> TickState {
    TickState {
        tick: t.tick,
        poses: t.poses.map(|p| [p.x, p.y, p.heading]),
        phase: t.phase,
        roles: t.roles,
        outcome: t.outcome,
        commanded: None,
        pursuit_distances: Some(t.distances),
    }
}
