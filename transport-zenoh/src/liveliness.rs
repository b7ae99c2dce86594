//! Liveliness: each process of a run declares the token `pegsim/<run-id>/alive/<role>` for as
//! long as its session lives; an [`AliveWatcher`] reports roles whose token appears or
//! disappears. A killed process's TCP connections close at once, so its token goes with them;
//! a host that vanishes without closing them (power, cable) is noticed when Zenoh's lease
//! (`transport/link/tx/lease`: pegsim's [`crate::session::LEASE_MS`] unless the config file
//! says otherwise) runs out.

use std::time::Instant;

use pegsim_interfaces::names::ProcessRole;
use zenoh::handlers::FifoChannelHandler;
use zenoh::liveliness::LivelinessToken;
use zenoh::sample::{Sample, SampleKind};
use zenoh::{Session, Wait};

use crate::error::ZenohError;
use crate::keys;

/// The token that says "this role is alive" while it is held (dropping it undeclares it).
pub struct AliveToken {
    _token: LivelinessToken,
    key: String,
}

impl AliveToken {
    /// Declare `role`'s token in run `run_id`.
    pub fn declare(
        session: &Session,
        run_id: &str,
        role: ProcessRole,
    ) -> Result<AliveToken, ZenohError> {
        let key = keys::alive(run_id, role)?;
        let token = session
            .liveliness()
            .declare_token(key.clone())
            .wait()
            .map_err(|source| ZenohError::Declare {
                what: "liveliness token",
                key: key.clone(),
                source,
            })?;
        Ok(AliveToken { _token: token, key })
    }

    /// The token's key expression.
    pub fn key(&self) -> &str {
        &self.key
    }
}

/// Whether a role came or went.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Presence {
    /// Its token appeared (or was there when the watcher started).
    Appeared,
    /// Its token disappeared: the process ended, was killed, or its host was lost.
    Disappeared,
}

/// A role that came or went.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct PresenceChange {
    /// Which process.
    pub role: ProcessRole,
    /// Came or went.
    pub presence: Presence,
}

/// Watches the liveliness tokens of one run.
pub struct AliveWatcher {
    inner: zenoh::pubsub::Subscriber<FifoChannelHandler<Sample>>,
    run_id: String,
    key: String,
}

impl AliveWatcher {
    /// Watch run `run_id`; the tokens already declared are reported first, as appearances.
    pub fn watch(session: &Session, run_id: &str) -> Result<AliveWatcher, ZenohError> {
        let key = keys::alive_all(run_id)?;
        let inner = session
            .liveliness()
            .declare_subscriber(key.clone())
            .history(true)
            .wait()
            .map_err(|source| ZenohError::Declare {
                what: "liveliness subscriber",
                key: key.clone(),
                source,
            })?;
        Ok(AliveWatcher {
            inner,
            run_id: run_id.to_string(),
            key,
        })
    }

    /// The next change, blocking until one comes or `deadline` passes (`Ok(None)`). A token
    /// under the run's `alive/` whose last part is no role is skipped with a warning (another
    /// program may declare one; it must not stop the watcher).
    pub fn next_change(&self, deadline: Instant) -> Result<Option<PresenceChange>, ZenohError> {
        loop {
            let sample = match self.inner.recv_deadline(deadline) {
                Ok(Some(sample)) => sample,
                Ok(None) => return Ok(None),
                Err(_) => {
                    return Err(ZenohError::Closed {
                        key: self.key.clone(),
                    })
                }
            };
            let key = sample.key_expr().as_str();
            let Some(role) = keys::role_of_alive_key(&self.run_id, key) else {
                tracing::warn!(key, "liveliness token of no pegsim role; ignored");
                continue;
            };
            let presence = match sample.kind() {
                SampleKind::Put => Presence::Appeared,
                SampleKind::Delete => Presence::Disappeared,
            };
            return Ok(Some(PresenceChange { role, presence }));
        }
    }

    /// Wait until `role` shows `presence`, skipping other changes; `Ok(false)` at the deadline.
    pub fn wait_for(
        &self,
        role: ProcessRole,
        presence: Presence,
        deadline: Instant,
    ) -> Result<bool, ZenohError> {
        while let Some(change) = self.next_change(deadline)? {
            if change == (PresenceChange { role, presence }) {
                return Ok(true);
            }
        }
        Ok(false)
    }
}
