//! Removes the shared-memory leftovers of processes that died without cleaning up (kill -9).

use crate::Ipc;
use iceoryx2::prelude::*;

/// Cleans the resources of every dead iceoryx2 node; returns how many were removed.
pub fn cleanup_dead_nodes() -> usize {
    let mut removed = 0;
    let result = Node::<Ipc>::list(Config::global_config(), |state| {
        if let NodeState::<Ipc>::Dead(view) = state {
            match view.try_remove_stale_resources() {
                Ok(_) => removed += 1,
                Err(e) => tracing::debug!("could not clean a dead node: {e:?}"),
            }
        }
        CallbackProgression::Continue
    });
    if let Err(e) = result {
        tracing::warn!("listing iceoryx2 nodes failed: {e:?}");
    }
    if removed > 0 {
        tracing::info!("removed the stale resources of {removed} dead node(s)");
    }
    removed
}
