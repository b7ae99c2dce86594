//! [`RunWatch`] over iceoryx2: how `pegsim run` follows its run.

use std::time::Duration;

use super::{LaunchError, Progress, RunWatch};
use crate::signals;

/// A run followed over iceoryx2: a `supervisor` node of the run reading its ground truth, and
/// the removal of the run's dead nodes.
pub struct IceoryxWatch {
    run_id: String,
    port: Option<Port>,
}

struct Port {
    node: iceoryx2::node::Node<pegsim_transport::Svc>,
    truth: pegsim_transport::Receiver<pegsim_interfaces::GroundTruth>,
}

impl IceoryxWatch {
    /// A watch on run `run_id`; it opens its node when attached.
    pub fn new(run_id: &str) -> IceoryxWatch {
        IceoryxWatch {
            run_id: run_id.to_string(),
            port: None,
        }
    }
}

impl RunWatch for IceoryxWatch {
    fn attach(&mut self) -> Result<(), LaunchError> {
        let node = pegsim_transport::open_node(&self.run_id, "supervisor")
            .map_err(LaunchError::Monitor)?;
        let truth = pegsim_transport::subscriber::<pegsim_interfaces::GroundTruth>(
            &node,
            &pegsim_interfaces::names::truth(&self.run_id),
        )
        .map_err(LaunchError::Monitor)?;
        self.port = Some(Port { node, truth });
        Ok(())
    }

    fn follow(&mut self, progress: &mut Progress) {
        if let Some(port) = &self.port {
            let _ = port.truth.drain(|t| {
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
