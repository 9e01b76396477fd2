//! The command desk: every `DO_REPOSITION` addressed to the daemon gets an
//! answer at once, whatever the daemon is doing. A task per connection
//! reads the link's command channel; while no job runs it queues the
//! command for the main loop (which answers IN_PROGRESS when it takes it,
//! then ACCEPTED or FAILED); while a job runs it answers IN_PROGRESS to a
//! copy of the command being flown, DENIED to a source that may not send
//! goals, and TEMPORARILY_REJECTED to anything else, which is then never
//! flown (the ground station may send it again). A job that begins answers
//! the commands still queued TEMPORARILY_REJECTED, so no command waits
//! unanswered behind a job.

use crate::link::conn::{LinkSender, Received};
use crate::link::Link;
use mavlink::dialects::ardupilotmega::{MavCmd, MavMessage, MavResult, COMMAND_ACK_DATA, COMMAND_INT_DATA};
use std::sync::{Arc, Mutex};
use tokio::sync::broadcast::error::RecvError;
use tokio::sync::mpsc;
use tracing::{info, warn};

/// A command as the desk tells copies apart: (system, component, x, y, z bits).
pub(crate) type CommandKey = (u8, u8, i32, i32, u32);

/// The key of a command from `system`/`component`.
pub(crate) fn key_of(system: u8, component: u8, c: &COMMAND_INT_DATA) -> CommandKey {
    (system, component, c.x, c.y, c.z.to_bits())
}

/// The COMMAND_ACK of a `DO_REPOSITION` from `system`/`component`.
pub(crate) fn ack(system: u8, component: u8, result: MavResult) -> MavMessage {
    MavMessage::COMMAND_ACK(COMMAND_ACK_DATA {
        command: MavCmd::MAV_CMD_DO_REPOSITION,
        result,
        progress: 0,
        result_param2: 0,
        target_system: system,
        target_component: component,
    })
}

/// What the desk knows: whether a job runs, and which command it flies.
#[derive(Debug, Default, Clone, Copy, PartialEq, Eq)]
pub(crate) struct Desk {
    busy: bool,
    running: Option<CommandKey>,
}

/// What becomes of a command that arrives.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) enum Arrival {
    /// For the main loop, which takes it within a poll interval.
    Queue,
    /// Answered now, and not flown.
    Answer(MavResult),
}

impl Desk {
    /// A command with `key` arrives; `allowed` says whether its source may send goals.
    pub(crate) fn arrive(&self, key: CommandKey, allowed: bool) -> Arrival {
        match (self.busy, allowed, self.running == Some(key)) {
            (false, _, _) => Arrival::Queue,
            (true, false, _) => Arrival::Answer(MavResult::MAV_RESULT_DENIED),
            (true, true, true) => Arrival::Answer(MavResult::MAV_RESULT_IN_PROGRESS),
            (true, true, false) => Arrival::Answer(MavResult::MAV_RESULT_TEMPORARILY_REJECTED),
        }
    }
}

/// A command taken from the queue.
pub(crate) struct Command {
    /// Sender's system.
    pub(crate) system: u8,
    /// Sender's component.
    pub(crate) component: u8,
    /// The command.
    pub(crate) command: COMMAND_INT_DATA,
    /// Whether its source may send goals (the autopilot or `link.goal_systems`).
    pub(crate) allowed: bool,
}

/// The desk of one connection: its task, and the queue it fills.
pub(crate) struct CommandDesk {
    desk: Arc<Mutex<Desk>>,
    queue: mpsc::UnboundedReceiver<Command>,
    sender: LinkSender,
    task: tokio::task::JoinHandle<()>,
}

impl Drop for CommandDesk {
    fn drop(&mut self) {
        self.task.abort();
    }
}

impl CommandDesk {
    /// Opens the desk on `link`; goals may come from `allowed` systems.
    pub(crate) fn open(link: &Link, allowed: Vec<u8>) -> CommandDesk {
        let desk = Arc::new(Mutex::new(Desk::default()));
        let (tx, queue) = mpsc::unbounded_channel();
        let sender = link.sender();
        let task = tokio::spawn(serve(link.subscribe_commands(), Arc::clone(&desk), tx, sender.clone(), allowed));
        CommandDesk { desk, queue, sender, task }
    }

    /// The next queued command, if any.
    pub(crate) fn next(&mut self) -> Option<Command> {
        self.queue.try_recv().ok()
    }

    /// A job begins (flying `running`, if it is a command): from now on
    /// arrivals are answered at once, and what is still queued is refused.
    pub(crate) async fn begin(&mut self, running: Option<CommandKey>) {
        if let Ok(mut d) = self.desk.lock() {
            *d = Desk { busy: true, running };
        }
        while let Ok(c) = self.queue.try_recv() {
            info!(system = c.system, "DO_REPOSITION while a job begins; answered TEMPORARILY_REJECTED");
            let _ = self.sender.send(&ack(c.system, c.component, MavResult::MAV_RESULT_TEMPORARILY_REJECTED)).await;
        }
    }

    /// The job ended: arrivals are queued again.
    pub(crate) fn end(&mut self) {
        if let Ok(mut d) = self.desk.lock() {
            *d = Desk::default();
        }
    }
}

/// The desk's task: reads commands until the link goes.
async fn serve(
    mut commands: tokio::sync::broadcast::Receiver<Arc<Received>>,
    desk: Arc<Mutex<Desk>>,
    tx: mpsc::UnboundedSender<Command>,
    sender: LinkSender,
    allowed: Vec<u8>,
) {
    let me = sender.me();
    loop {
        let m = match commands.recv().await {
            Ok(m) => m,
            Err(RecvError::Lagged(n)) => {
                warn!(missed = n, "more commands came than the daemon could keep; some were lost");
                continue;
            }
            Err(RecvError::Closed) => return,
        };
        let MavMessage::COMMAND_INT(c) = &m.msg else { continue };
        if c.command != MavCmd::MAV_CMD_DO_REPOSITION
            || c.target_system != me.system
            || c.target_component != me.component
        {
            continue;
        }
        let may = allowed.contains(&m.system);
        let arrival = {
            let Ok(d) = desk.lock() else { return };
            let arrival = d.arrive(key_of(m.system, m.component, c), may);
            if arrival == Arrival::Queue {
                // Under the lock: a job that begins after this finds it in the queue.
                let command = Command { system: m.system, component: m.component, command: c.clone(), allowed: may };
                let _ = tx.send(command);
            }
            arrival
        };
        if let Arrival::Answer(result) = arrival {
            info!(system = m.system, ?result, "DO_REPOSITION while a job runs");
            let _ = sender.send(&ack(m.system, m.component, result)).await;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_command_is_queued_when_idle_and_answered_at_once_while_a_job_runs() {
        let key = (77, 190, 1, 2, 0);
        let idle = Desk::default();
        assert_eq!(idle.arrive(key, true), Arrival::Queue);
        assert_eq!(idle.arrive(key, false), Arrival::Queue, "the main loop denies it, with an event");
        let flying = Desk { busy: true, running: Some(key) };
        assert_eq!(flying.arrive(key, true), Arrival::Answer(MavResult::MAV_RESULT_IN_PROGRESS));
        let other = (77, 190, 5, 2, 0);
        assert_eq!(flying.arrive(other, true), Arrival::Answer(MavResult::MAV_RESULT_TEMPORARILY_REJECTED));
        assert_eq!(flying.arrive(other, false), Arrival::Answer(MavResult::MAV_RESULT_DENIED));
        let inbox_job = Desk { busy: true, running: None };
        assert_eq!(inbox_job.arrive(key, true), Arrival::Answer(MavResult::MAV_RESULT_TEMPORARILY_REJECTED));
    }
}
