//! [`RunWatch`] over iceoryx2: how `pegsim run` follows its run.

use std::time::Duration;

use super::{LaunchError, Progress, RunWatch};
use crate::signals;

/// A run followed over iceoryx2: a `supervisor` node of the run reading its ground truth (when
/// the world is on this host), and the removal of the run's dead nodes.
pub struct IceoryxWatch {
    run_id: String,
    read_truth: bool,
    port: Option<Port>,
}

struct Port {
    node: iceoryx2::node::Node<pegsim_transport::Svc>,
    truth: Option<pegsim_transport::Receiver<pegsim_interfaces::GroundTruth>>,
}

impl IceoryxWatch {
    /// A watch on run `run_id` whose world is on this host; it opens its node when attached.
    pub fn new(run_id: &str) -> IceoryxWatch {
        IceoryxWatch {
            run_id: run_id.to_string(),
            read_truth: true,
            port: None,
        }
    }

    /// A watch on the processes of run `run_id` on a host without the world (`pegsim host`):
    /// the node (signals, dead nodes) but no ground truth, which no process here publishes.
    pub fn without_truth(run_id: &str) -> IceoryxWatch {
        IceoryxWatch {
            read_truth: false,
            ..IceoryxWatch::new(run_id)
        }
    }
}

impl RunWatch for IceoryxWatch {
    fn attach(&mut self) -> Result<(), LaunchError> {
        let node = pegsim_transport::open_node(&self.run_id, "supervisor")
            .map_err(LaunchError::Monitor)?;
        let truth = if self.read_truth {
            Some(
                pegsim_transport::subscriber::<pegsim_interfaces::GroundTruth>(
                    &node,
                    &pegsim_interfaces::names::truth(&self.run_id),
                )
                .map_err(LaunchError::Monitor)?,
            )
        } else {
            None
        };
        self.port = Some(Port { node, truth });
        Ok(())
    }

    fn follow(&mut self, progress: &mut Progress) {
        if let Some(truth) = self.port.as_ref().and_then(|p| p.truth.as_ref()) {
            let _ = truth.drain(|t| {
                progress.tick = Some(t.tick);
                progress.game_over |= t.outcome != pegsim_interfaces::Outcome::Running.code();
            });
        }
    }

    fn pause(&mut self, timeout: Duration) {
        let Some(port) = &self.port else {
            std::thread::sleep(timeout);
            return;
        };
        // Where the signals are not blocked (a library caller), iceoryx2 reports them here.
        if let Err(iceoryx2::node::NodeWaitFailure::TerminationRequest) = port.node.wait(timeout) {
            signals::note(nix::sys::signal::Signal::SIGTERM as i32);
        }
    }

    fn clean_dead(&mut self) {
        pegsim_transport::cleanup_run_dead_nodes(&self.run_id);
    }
}
