//! The coordinator's ports over Zenoh (`--transport zenoh`, [`CoordinatorPorts`] for
//! [`crate::relay::relay`]): team messages in on `pegsim/<run>/team/up` through a subscriber
//! callback into the coordinator's one [`Mailbox`], team states out on
//! `pegsim/<run>/team/down` (to the pursuers and the world alike), and the game's end from
//! the world's last ground truth on `pegsim/<run>/over`. Fault tolerant like iceoryx2: the
//! coordinator says hello until the first tick begins and answers a restarted pursuer's hello
//! with the last team state. It watches the run's liveliness tokens too: under `stall` a tick
//! does not wait for a pursuer whose token is gone.

use std::time::{Duration, Instant};

use pegsim_interfaces::names::ProcessRole;
use pegsim_interfaces::{AgentId, GroundTruth, TeamMessage, TeamState, HELLO_TICK, N_PURSUERS};
use pegsim_transport::{launcher_pid, open_node, LossPolicy, TransportError, WaitOutcome};
use pegsim_zenoh::{
    keys, subscribe_into, watch_into, AliveToken, CallbackSubscriber, MailWait, Mailbox, Presence,
    PresenceChange, Publisher, RefusedMessage, Step, Wake, ZenohArgs, ZenohError,
};

use crate::relay::{relay, CoordinatorExit, CoordinatorPorts, Inbox};

/// What reaches the coordinator's mailbox.
// Moved once through the channel and never stored: boxing would allocate per message.
#[allow(clippy::large_enum_variant)]
enum Event {
    Team(Result<TeamMessage, RefusedMessage>),
    Over(Result<GroundTruth, RefusedMessage>),
    Presence(PresenceChange),
}

/// How an event wakes the coordinator's wait: a tick's team messages are counted (the wait for
/// the rest of a tick is woken once, by the last it needs); a hello, the game's end, a pursuer
/// gone or back and a refused message wake it at once.
fn wake(event: &Event) -> Wake {
    match event {
        Event::Team(Ok(m)) if m.tick != HELLO_TICK => Wake::Counted,
        _ => Wake::AtOnce,
    }
}

fn zenoh_error(e: ZenohError) -> TransportError {
    TransportError::io("zenoh", "coordinator", e.to_string())
}

/// Run the coordinator of run `run_id` over Zenoh (the session from `zenoh`). `deadline`
/// bounds the wait for the rest of a tick's messages once the first has come; `idle` the
/// wait for a tick to begin.
pub fn run(
    run_id: &str,
    zenoh: &ZenohArgs,
    policy: LossPolicy,
    deadline: Duration,
    idle: Duration,
) -> Result<CoordinatorExit, TransportError> {
    // The role's iceoryx2 node first: a second coordinator of the run on this host is refused
    // (and SIGINT/SIGTERM are seen through it).
    let node = open_node(run_id, "coordinator")?;
    let session = zenoh.open().map_err(zenoh_error)?;
    let mailbox = Mailbox::counting(launcher_pid(), wake);
    let up = keys::team_up(run_id).map_err(zenoh_error)?;
    let over = keys::game_over(run_id).map_err(zenoh_error)?;
    let subscribers = vec![
        subscribe_into(&session, &up, mailbox.sender(), Event::Team).map_err(zenoh_error)?,
        subscribe_into(&session, &over, mailbox.sender(), Event::Over).map_err(zenoh_error)?,
        watch_into(&session, run_id, mailbox.sender(), Event::Presence).map_err(zenoh_error)?,
    ];
    let down = Publisher::declare(&session, &keys::team_down(run_id).map_err(zenoh_error)?)
        .map_err(zenoh_error)?;
    let _alive =
        AliveToken::declare(&session, run_id, ProcessRole::Coordinator).map_err(zenoh_error)?;
    let mut ports = ZenohCoordinatorPorts {
        node: &node,
        mailbox,
        down,
        _subscribers: subscribers,
        game_over: false,
        gone: [false; N_PURSUERS],
    };
    relay(&mut ports, policy, deadline, idle)
}

/// The coordinator's Zenoh ports.
struct ZenohCoordinatorPorts<'n> {
    node: &'n pegsim_transport::IpcNode,
    mailbox: Mailbox<Event>,
    down: Publisher<TeamState>,
    _subscribers: Vec<CallbackSubscriber>,
    game_over: bool,
    /// The pursuers whose liveliness token disappeared and has not come back.
    gone: [bool; N_PURSUERS],
}

impl CoordinatorPorts for ZenohCoordinatorPorts<'_> {
    fn send_state(&mut self, state: &TeamState) -> Result<(), TransportError> {
        self.down.put(state).map_err(zenoh_error)
    }

    fn wait(
        &mut self,
        until: Instant,
        inbox: &mut dyn Inbox,
    ) -> Result<WaitOutcome, TransportError> {
        let game_over = &mut self.game_over;
        let gone = &mut self.gone;
        let mut handle = |event: Option<Event>| -> Step {
            match event {
                None => {
                    return if inbox.ready() {
                        Step::Ready
                    } else {
                        Step::WaitFor(inbox.awaited())
                    };
                }
                Some(Event::Team(Ok(m))) => inbox.arrived(m),
                Some(Event::Over(Ok(_))) => {
                    *game_over = true;
                    return Step::Interrupt;
                }
                Some(Event::Presence(change)) => {
                    if let ProcessRole::Agent(AgentId::Pursuer(n)) = change.role {
                        if let Some(g) = gone.get_mut(usize::from(n).wrapping_sub(1)) {
                            *g = change.presence == Presence::Disappeared;
                        }
                    }
                }
                Some(Event::Team(Err(refused)) | Event::Over(Err(refused))) => {
                    tracing::warn!(%refused, "message refused");
                }
            }
            Step::Wait
        };
        let node = self.node;
        let outcome = self
            .mailbox
            .wait(until, &mut handle, &|| node.wait(Duration::ZERO).is_err());
        Ok(match outcome {
            MailWait::Ready => WaitOutcome::Ready,
            // The game is over: ends as timed out, with game_over() true.
            MailWait::TimedOut | MailWait::Interrupted => WaitOutcome::TimedOut,
            MailWait::Terminated => WaitOutcome::Terminated,
            MailWait::Orphaned => WaitOutcome::Orphaned,
        })
    }

    fn game_over(&self) -> bool {
        self.game_over
    }

    fn gone(&self) -> [bool; N_PURSUERS] {
        self.gone
    }
}
