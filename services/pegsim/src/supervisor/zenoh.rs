//! [`RunWatch`] over Zenoh: how `pegsim host` follows a run whose world may be on another host.
//!
//! The host's own processes are still watched over iceoryx2 on this host (the node that sees
//! SIGINT/SIGTERM, the removal of dead nodes, ground truth when the world is here); what only
//! the network can say — that the game is over, when the world is elsewhere — comes from the
//! world's last ground truth on `pegsim/<run-id>/over`, the one sample of the game a host
//! without the world receives besides its own agents' traffic (docs/zenoh.md, key scoping) —
//! and that the world is gone, when its liveliness token disappears without that last word
//! (a killed world, its host lost) and does not come back within the tick deadline.

use std::time::{Duration, Instant};

use pegsim_interfaces::names::ProcessRole;
use pegsim_interfaces::GroundTruth;
use pegsim_zenoh::{keys, AliveWatcher, Presence, Session, Subscriber, ZenohArgs, ZenohError};

use super::{IceoryxWatch, LaunchError, Progress, RunWatch};

/// A run followed over Zenoh for the game's end, over iceoryx2 for everything on this host.
pub struct ZenohWatch {
    local: IceoryxWatch,
    run_id: String,
    zenoh: ZenohArgs,
    over: Option<Link>,
    world_here: bool,
    /// How long the world may be gone before this host gives the game up.
    patience: Duration,
    world_gone_since: Option<Instant>,
}

/// How long a host without the world waits for the world's token before it gives up, without
/// starting its processes (the agents' own idle limit, `--idle-ms`, is 60 s too).
const WORLD_JOIN_WAIT: Duration = Duration::from_secs(60);

struct Link {
    // Declared before the session: the subscriptions go first.
    over: Subscriber<GroundTruth>,
    alive: AliveWatcher,
    _session: Session,
}

impl ZenohWatch {
    /// A watch on run `run_id` through a session opened with `zenoh` (the host's flags);
    /// `world_here`: the world is one of this host's processes (its ground truth is read
    /// locally, over iceoryx2); else a world gone for longer than `patience` ends the run here.
    pub fn new(
        run_id: &str,
        zenoh: &ZenohArgs,
        world_here: bool,
        patience: Duration,
    ) -> ZenohWatch {
        let local = if world_here {
            IceoryxWatch::new(run_id)
        } else {
            IceoryxWatch::without_truth(run_id)
        };
        ZenohWatch {
            local,
            run_id: run_id.to_string(),
            zenoh: zenoh.clone(),
            over: None,
            world_here,
            patience,
            world_gone_since: None,
        }
    }
}

impl RunWatch for ZenohWatch {
    fn attach(&mut self) -> Result<(), LaunchError> {
        self.local.attach()?;
        let open = || -> Result<_, ZenohError> {
            let session = self.zenoh.open()?;
            let over = Subscriber::declare(&session, &keys::game_over(&self.run_id)?)?;
            let alive = AliveWatcher::watch(&session, &self.run_id)?;
            Ok(Link {
                over,
                alive,
                _session: session,
            })
        };
        let link = self.over.insert(open().map_err(LaunchError::Network)?);
        if !self.world_here {
            // This host's processes start once the world is seen: a session that is still in
            // its connect back-off (Zenoh retries after 0.1, 0.2, 0.4, 0.8, then every 1 s)
            // when a short-lived world comes and goes would never hear of it, nor of its end.
            let limit = Instant::now() + WORLD_JOIN_WAIT;
            loop {
                let step = (Instant::now() + Duration::from_millis(100)).min(limit);
                match link
                    .alive
                    .wait_for(ProcessRole::World, Presence::Appeared, step)
                {
                    Ok(true) => break,
                    Ok(false) => {}
                    Err(e) => return Err(LaunchError::Network(e)),
                }
                self.local.pause(Duration::ZERO);
                if let Some(signal) = super::signals::requested() {
                    return Err(LaunchError::Terminated(signal));
                }
                if Instant::now() >= limit {
                    return Err(LaunchError::WorldNeverSeen(WORLD_JOIN_WAIT));
                }
            }
            tracing::info!("the world's liveliness token is there; starting this host's processes");
        }
        Ok(())
    }

    fn follow(&mut self, progress: &mut Progress) {
        self.local.follow(progress);
        let Some(link) = &self.over else { return };
        loop {
            match link.alive.next_change(Instant::now()) {
                Ok(Some(change)) if change.role == ProcessRole::World => {
                    tracing::info!(presence = ?change.presence, "the world's liveliness token");
                    self.world_gone_since =
                        (change.presence == Presence::Disappeared).then(Instant::now);
                }
                Ok(Some(_)) => {}
                Ok(None) => break,
                Err(e) => {
                    tracing::error!(error = %e, "the world's liveliness can no longer be seen");
                    break;
                }
            }
        }
        if !self.world_here {
            progress.world_gone = self.world_gone_since.is_some();
            progress.world_lost |= self
                .world_gone_since
                .is_some_and(|since| since.elapsed() > self.patience);
        }
        loop {
            match link.over.try_recv() {
                Ok(Some(last)) => {
                    progress.game_over = true;
                    progress.tick = Some(progress.tick.map_or(last.tick, |t| t.max(last.tick)));
                }
                Ok(None) => break,
                // Anyone on the network may publish on the key: a wrong payload is no end.
                Err(ZenohError::Refused(refused)) => {
                    tracing::warn!(%refused, "message refused");
                }
                Err(e) => {
                    tracing::error!(error = %e, "the game's end can no longer be heard");
                    break;
                }
            }
        }
    }

    fn pause(&mut self, timeout: Duration) {
        self.local.pause(timeout);
    }

    fn clean_dead(&mut self) {
        self.local.clean_dead();
    }
}
