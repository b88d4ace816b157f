//! A gamepad through gilrs, as a [`Joystick`] (feature `gamepad`).
//!
//! Buttons, by gilrs's names for a standard layout: the deadman is `LeftTrigger` (L1, the left
//! shoulder button), stop is `East` (B on an Xbox pad, circle on a PlayStation pad). gilrs's
//! y axes are positive up, which is the module [`crate::joystick`]'s "forward".

use crate::joystick::{Joystick, JoystickState};
use gilrs::{Axis, Button, GamepadId, Gilrs, GilrsBuilder};

/// Why no gamepad could be opened.
#[derive(Debug, thiserror::Error)]
pub enum GamepadError {
    /// The gamepad library could not start (no udev, no permission on `/dev/input`).
    #[error("no gamepad found: cannot list gamepads: {0}")]
    Backend(String),
    /// None is connected.
    #[error("no gamepad found: connect one (and check that this user may read /dev/input/event*)")]
    NoneConnected,
    /// The one asked for is not connected.
    #[error("no gamepad found with id {id}; connected: {connected}")]
    NoSuchId {
        /// The id asked for.
        id: usize,
        /// The connected gamepads, "id: name" each.
        connected: String,
    },
}

/// One gamepad, read through gilrs.
pub struct GilrsJoystick {
    gilrs: Gilrs,
    id: GamepadId,
    name: String,
}

impl GilrsJoystick {
    /// Opens the gamepad with id `id`, or the first connected one.
    pub fn open(id: Option<usize>) -> Result<Self, GamepadError> {
        // Force feedback starts a thread of its own; the leader only reads.
        let gilrs = match GilrsBuilder::new().with_force_feedback(false).build() {
            Ok(gilrs) => gilrs,
            Err(gilrs::Error::NotImplemented(_)) => {
                return Err(GamepadError::Backend("this platform has no gamepad support".into()));
            }
            Err(err) => return Err(GamepadError::Backend(err.to_string())),
        };
        let connected: Vec<(usize, GamepadId, String)> = gilrs
            .gamepads()
            .map(|(gid, pad)| (usize::from(gid), gid, pad.name().to_string()))
            .collect();
        if connected.is_empty() {
            return Err(GamepadError::NoneConnected);
        }
        let chosen = match id {
            None => connected.first(),
            Some(id) => connected.iter().find(|(n, _, _)| *n == id),
        };
        match chosen {
            Some((_, gid, name)) => Ok(Self { gilrs, id: *gid, name: name.clone() }),
            None => Err(GamepadError::NoSuchId {
                id: id.unwrap_or_default(),
                connected: connected
                    .iter()
                    .map(|(n, _, name)| format!("{n}: {name}"))
                    .collect::<Vec<_>>()
                    .join(", "),
            }),
        }
    }

    /// The gamepad's name as the system reports it.
    pub fn name(&self) -> &str {
        &self.name
    }

    /// Its gilrs id (what `--gamepad-id` takes).
    pub fn id(&self) -> usize {
        usize::from(self.id)
    }
}

impl Joystick for GilrsJoystick {
    fn poll(&mut self) -> JoystickState {
        // gilrs updates its gamepads' state as their events are taken.
        while self.gilrs.next_event().is_some() {}
        match self.gilrs.connected_gamepad(self.id) {
            None => JoystickState::DISCONNECTED,
            Some(pad) => JoystickState {
                connected: true,
                left_x: f64::from(pad.value(Axis::LeftStickX)),
                left_y: f64::from(pad.value(Axis::LeftStickY)),
                right_x: f64::from(pad.value(Axis::RightStickX)),
                deadman: pad.is_pressed(Button::LeftTrigger),
                stop: pad.is_pressed(Button::East),
            },
        }
    }
}
