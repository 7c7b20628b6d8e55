use crate::tap::Tap;
use crate::{Error, Ipc, Namespace, Result, Shutdown};
use iceoryx2::node::{Node, NodeBuilder, NodeState};
use iceoryx2::prelude::{
    CallbackProgression, NodeName, SignalHandlingMode, WaitSet, WaitSetBuilder,
};
use ipc_types::Stage;

/// One process's place in the pipeline: its iceoryx2 node in a namespace, its stage for the
/// trace stamps, the shutdown flag, and its [`Tap`] when `ROBOT_TAP_DIR` asks for one.
#[derive(Debug)]
pub struct Context {
    node: Node<Ipc>,
    namespace: Namespace,
    process: String,
    stage: Option<Stage>,
    shutdown: Shutdown,
    tap: Option<Tap>,
}

impl Context {
    /// Creates the node `<namespace>-<process>` and removes the resources that dead nodes (a
    /// process killed with SIGKILL) left in `/tmp/iceoryx2` and `/dev/shm`, so a restarted
    /// process can reopen its services.
    ///
    /// iceoryx2's own signal handling is disabled: [`Shutdown`] owns SIGINT, SIGTERM and SIGHUP.
    pub fn new(
        namespace: Namespace,
        process: &str,
        stage: Option<Stage>,
        shutdown: Shutdown,
    ) -> Result<Self> {
        iceoryx2::prelude::set_log_level_from_env_or(iceoryx2::prelude::LogLevel::Error);
        let name = format!("{namespace}-{process}");
        let node_err = |reason: String| Error::Node {
            name: name.clone(),
            reason,
        };
        let node_name = NodeName::new(&name).map_err(|e| node_err(format!("{e:?}")))?;
        let node = NodeBuilder::new()
            .name(&node_name)
            .signal_handling_mode(SignalHandlingMode::Disabled)
            .create::<Ipc>()
            .map_err(|e| node_err(e.to_string()))?;
        let ctx = Context {
            node,
            namespace,
            process: process.to_owned(),
            stage,
            shutdown,
            tap: Tap::from_env(process),
        };
        let cleaned = ctx.cleanup_dead_nodes();
        if cleaned > 0 {
            tracing::info!(cleaned, "removed stale iceoryx2 resources of dead nodes");
        }
        Ok(ctx)
    }

    /// Removes the resources of every dead node; returns how many nodes were cleaned.
    pub fn cleanup_dead_nodes(&self) -> usize {
        let mut cleaned = 0;
        let _ = Node::<Ipc>::list(self.node.config(), |state| {
            if let NodeState::Dead(view) = state
                && view.try_remove_stale_resources().is_ok()
            {
                cleaned += 1;
            }
            CallbackProgression::Continue
        });
        cleaned
    }

    pub fn node(&self) -> &Node<Ipc> {
        &self.node
    }

    pub fn namespace(&self) -> &Namespace {
        &self.namespace
    }

    pub fn process(&self) -> &str {
        &self.process
    }

    pub fn stage(&self) -> Option<Stage> {
        self.stage
    }

    pub fn shutdown(&self) -> &Shutdown {
        &self.shutdown
    }

    /// The process's tap, when one is on (see [`crate::tap`]): its publishers record what they
    /// send; the process records what it hands to its step with [`Self::tap_input`] and
    /// [`Self::tap_event`].
    pub fn tap(&self) -> Option<&Tap> {
        self.tap.as_ref()
    }

    /// Records a sample handed to the step at `t_ns` (nothing when no tap is on).
    pub fn tap_input<T: ipc_types::Topic>(&self, t_ns: u64, sample: &T) {
        if let Some(tap) = &self.tap {
            tap.input(t_ns, sample);
        }
    }

    /// Records an event given to the step at `t_ns` (nothing when no tap is on).
    pub fn tap_event(&self, t_ns: u64, name: &str, bytes: &[u8]) {
        if let Some(tap) = &self.tap {
            tap.event(t_ns, name, bytes);
        }
    }

    /// A WaitSet for this process's loop; signals interrupt its waits (see [`Shutdown`]).
    pub fn waitset(&self) -> Result<WaitSet<Ipc>> {
        WaitSetBuilder::new()
            .signal_handling_mode(SignalHandlingMode::Disabled)
            .create::<Ipc>()
            .map_err(|e| Error::Wait(e.to_string()))
    }
}

impl Drop for Context {
    fn drop(&mut self) {
        if let Some(tap) = &self.tap {
            tap.close();
        }
    }
}
