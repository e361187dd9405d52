//! The supervisor's end of `<prefix>/arming`: `servo arm` and `servo disarm`, once the command
//! channel accepted them, are published here for the control process, which fades its
//! corrections in or out (`services/control/src/arming.rs`).

use iceoryx2::{node::Node, port::publisher::Publisher};
use servo_messages::{ArmingV1, ipc};

type Ipc = iceoryx2::service::ipc::Service;

/// Publishes arming requests.
pub struct ArmingSender {
    _node: Node<Ipc>,
    publisher: Publisher<Ipc, ArmingV1, ()>,
    sequence: u32,
}

impl std::fmt::Debug for ArmingSender {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("ArmingSender")
            .field("sequence", &self.sequence)
            .finish_non_exhaustive()
    }
}

impl ArmingSender {
    pub fn open(prefix: &str) -> anyhow::Result<Self> {
        let node = ipc::node("supervisor-arming")?;
        let publisher = ipc::arming(&node, prefix)?
            .publisher_builder()
            .create()
            .map_err(|e| ipc::IpcError::new(prefix, "arming publisher", e))?;
        Ok(Self {
            _node: node,
            publisher,
            sequence: 0,
        })
    }

    /// Asks control to arm (`true`) or disarm.
    pub fn send(&mut self, armed: bool) -> anyhow::Result<()> {
        self.sequence = self.sequence.wrapping_add(1);
        self.publisher
            .send_copy(ArmingV1 {
                armed: u32::from(armed),
                sequence: self.sequence,
            })
            .map_err(|e| anyhow::anyhow!("publishing the arming request: {e:?}"))?;
        Ok(())
    }
}
