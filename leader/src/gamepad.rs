//! A gamepad read straight from Linux's evdev devices (`/dev/input/event*`), as a [`Joystick`].
//!
//! No udev and no system library: the kernel's event devices are read with ioctls (the `evdev`
//! crate, pure Rust), so the leader builds with nothing but the Rust toolchain. The state is asked
//! of the kernel at every poll (the keys held, the axes' values), never reconstructed from an
//! event queue, so a slow poll cannot leave a button "held" that was let go.
//!
//! Controls, by the kernel's names for a gamepad (the same codes on Xbox and PlayStation pads
//! under Linux's `xpad`, `hid-microsoft` and `hid-playstation` drivers): the deadman is `BTN_TL`
//! (L1, the left shoulder button), stop is `BTN_EAST` (B on an Xbox pad, circle on a PlayStation
//! pad); the left stick is `ABS_X`/`ABS_Y`, the right stick's x is `ABS_RX`. Linux's y axes grow
//! downwards (towards the user), so forward, the module [`crate::joystick`]'s positive y, is the
//! axis negated.
//!
//! Hot-plug: a gamepad that goes (unplugged, out of Bluetooth range) reads as
//! [`JoystickState::DISCONNECTED`], which latches the stop in [`crate::joystick`]; while it is
//! gone `/dev/input` is scanned again at most once per [`RESCAN_PERIOD`] for the same model (its
//! name, vendor and product), which may come back under another `eventN`.

use crate::joystick::{Joystick, JoystickState};
use evdev::{AbsoluteAxisCode, Device, KeyCode};
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

/// How often a gone gamepad is looked for again.
pub const RESCAN_PERIOD: Duration = Duration::from_secs(1);

/// Where Linux puts its event devices.
pub const INPUT_DIR: &str = "/dev/input";

/// Why no gamepad could be opened.
#[derive(Debug, thiserror::Error)]
pub enum GamepadError {
    /// `/dev/input` cannot be listed (no input devices on this machine, or no permission).
    #[error("no gamepad found: cannot list {}: {source}", dir.display())]
    NoInputDir {
        /// The folder.
        dir: PathBuf,
        /// Why.
        source: std::io::Error,
    },
    /// None is connected.
    #[error(
        "no gamepad found: connect one (and check that this user may read /dev/input/event*, \
         e.g. is in the `input` group)"
    )]
    NoneConnected,
    /// The one asked for is not connected.
    #[error("no gamepad found with id {id} (/dev/input/event{id}); connected: {connected}")]
    NoSuchId {
        /// The id asked for.
        id: usize,
        /// The connected gamepads, "id: name" each.
        connected: String,
    },
}

/// An axis as the kernel reports it: its value and its range.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct RawAxis {
    /// The value now.
    pub value: i32,
    /// The value at one end.
    pub minimum: i32,
    /// The value at the other end.
    pub maximum: i32,
}

impl RawAxis {
    /// The axis in [-1, 1]: −1 at `minimum`, +1 at `maximum`, 0 half way (where a stick rests).
    /// An axis with an empty range reads 0.
    pub fn normalized(self) -> f64 {
        let (lo, hi) = (f64::from(self.minimum), f64::from(self.maximum));
        if hi <= lo {
            return 0.0;
        }
        ((2.0 * f64::from(self.value) - lo - hi) / (hi - lo)).clamp(-1.0, 1.0)
    }
}

/// What one reading of a gamepad holds, as the kernel names it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct RawPad {
    /// `ABS_X`: left stick, right is `maximum`.
    pub left_x: RawAxis,
    /// `ABS_Y`: left stick, towards the user is `maximum`.
    pub left_y: RawAxis,
    /// `ABS_RX`: right stick, right is `maximum`.
    pub right_x: RawAxis,
    /// `BTN_TL` held.
    pub l1: bool,
    /// `BTN_EAST` held.
    pub east: bool,
}

/// The module's mapping: a kernel reading to the project's joystick state (y negated, so that
/// forward is positive).
pub fn joystick_state(pad: &RawPad) -> JoystickState {
    JoystickState {
        connected: true,
        left_x: pad.left_x.normalized(),
        left_y: -pad.left_y.normalized(),
        right_x: pad.right_x.normalized(),
        deadman: pad.l1,
        stop: pad.east,
    }
}

/// Whether a device with these keys and axes is a gamepad this module can read: it has the
/// gamepad's face button `BTN_SOUTH`, the deadman and stop buttons, and both sticks' axes.
pub fn is_gamepad(
    has_key: impl Fn(KeyCode) -> bool,
    has_axis: impl Fn(AbsoluteAxisCode) -> bool,
) -> bool {
    [KeyCode::BTN_SOUTH, KeyCode::BTN_TL, KeyCode::BTN_EAST].into_iter().all(&has_key)
        && [AbsoluteAxisCode::ABS_X, AbsoluteAxisCode::ABS_Y, AbsoluteAxisCode::ABS_RX]
            .into_iter()
            .all(&has_axis)
}

/// The model of a gamepad, by which a gone one is recognised when it comes back.
#[derive(Debug, Clone, PartialEq, Eq)]
struct Model {
    name: String,
    vendor: u16,
    product: u16,
}

fn model(device: &Device) -> Model {
    let id = device.input_id();
    Model {
        name: device.name().unwrap_or("unnamed").to_string(),
        vendor: id.vendor(),
        product: id.product(),
    }
}

/// The event number of `/dev/input/eventN`.
fn event_number(path: &Path) -> Option<usize> {
    path.file_name()?.to_str()?.strip_prefix("event")?.parse().ok()
}

fn device_is_gamepad(device: &Device) -> bool {
    let keys = device.supported_keys();
    let axes = device.supported_absolute_axes();
    is_gamepad(
        |k| keys.is_some_and(|set| set.contains(k)),
        |a| axes.is_some_and(|set| set.contains(a)),
    )
}

/// The gamepads in `dir` (`/dev/input`) now, by event number; what is not an event device, or
/// cannot be opened, is passed over.
fn gamepads_in(dir: &Path) -> Result<Vec<(usize, Device)>, GamepadError> {
    let entries = std::fs::read_dir(dir)
        .map_err(|source| GamepadError::NoInputDir { dir: dir.to_path_buf(), source })?;
    let mut found: Vec<(usize, Device)> = entries
        .filter_map(|entry| {
            let path = entry.ok()?.path();
            let n = event_number(&path)?;
            let device = Device::open(&path).ok()?;
            device_is_gamepad(&device).then_some((n, device))
        })
        .collect();
    found.sort_by_key(|(n, _)| *n);
    Ok(found)
}

/// Reads the state of an open gamepad; `None` when it has gone.
fn read(device: &Device) -> Option<RawPad> {
    let abs = device.get_abs_state().ok()?;
    let keys = device.get_key_state().ok()?;
    let axis = |code: AbsoluteAxisCode| {
        let info = abs[usize::from(code.0)];
        RawAxis { value: info.value, minimum: info.minimum, maximum: info.maximum }
    };
    Some(RawPad {
        left_x: axis(AbsoluteAxisCode::ABS_X),
        left_y: axis(AbsoluteAxisCode::ABS_Y),
        right_x: axis(AbsoluteAxisCode::ABS_RX),
        l1: keys.contains(KeyCode::BTN_TL),
        east: keys.contains(KeyCode::BTN_EAST),
    })
}

/// One gamepad, read from its evdev device.
pub struct EvdevJoystick {
    device: Option<Device>,
    model: Model,
    dir: PathBuf,
    id: usize,
    last_scan: Instant,
}

impl EvdevJoystick {
    /// Opens the gamepad `/dev/input/event{id}`, or the first connected one.
    pub fn open(id: Option<usize>) -> Result<Self, GamepadError> {
        Self::open_in(Path::new(INPUT_DIR), id)
    }

    fn open_in(dir: &Path, id: Option<usize>) -> Result<Self, GamepadError> {
        let mut connected = gamepads_in(dir)?;
        if connected.is_empty() {
            return Err(GamepadError::NoneConnected);
        }
        let chosen = match id {
            None => Some(0),
            Some(id) => connected.iter().position(|(n, _)| *n == id),
        };
        let Some(index) = chosen else {
            return Err(GamepadError::NoSuchId {
                id: id.unwrap_or_default(),
                connected: connected
                    .iter()
                    .map(|(n, device)| format!("{n}: {}", model(device).name))
                    .collect::<Vec<_>>()
                    .join(", "),
            });
        };
        let (id, device) = connected.swap_remove(index);
        Ok(Self {
            model: model(&device),
            device: Some(device),
            dir: dir.to_path_buf(),
            id,
            last_scan: Instant::now(),
        })
    }

    /// The gamepad's name as the kernel reports it.
    pub fn name(&self) -> &str {
        &self.model.name
    }

    /// Its event number N (`/dev/input/eventN`, what `--gamepad-id` takes) when it was opened.
    pub fn id(&self) -> usize {
        self.id
    }

    /// Looks for the same model again, at most once per [`RESCAN_PERIOD`].
    fn reconnect(&mut self) {
        if self.last_scan.elapsed() < RESCAN_PERIOD {
            return;
        }
        self.last_scan = Instant::now();
        if let Ok(connected) = gamepads_in(&self.dir)
            && let Some((id, device)) =
                connected.into_iter().find(|(_, device)| model(device) == self.model)
        {
            self.id = id;
            self.device = Some(device);
        }
    }
}

impl Joystick for EvdevJoystick {
    fn poll(&mut self) -> JoystickState {
        if self.device.is_none() {
            self.reconnect();
        }
        match self.device.as_ref().map(read) {
            Some(Some(pad)) => joystick_state(&pad),
            Some(None) => {
                // Gone: the kernel answers ENODEV from now on. Look again after a while.
                self.device = None;
                self.last_scan = Instant::now();
                JoystickState::DISCONNECTED
            }
            None => JoystickState::DISCONNECTED,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn axis(value: i32, minimum: i32, maximum: i32) -> RawAxis {
        RawAxis { value, minimum, maximum }
    }

    #[test]
    fn an_axis_spans_minus_one_to_one_over_its_range_with_zero_half_way() {
        // An Xbox pad's signed 16-bit sticks and a PlayStation pad's unsigned 8-bit ones.
        for (lo, hi) in [(-32768, 32767), (0, 255)] {
            assert_eq!(axis(lo, lo, hi).normalized(), -1.0);
            assert_eq!(axis(hi, lo, hi).normalized(), 1.0);
            let mid = axis((lo + hi) / 2, lo, hi).normalized();
            assert!(mid.abs() <= 1.0 / f64::from(hi - lo), "{mid}");
            // Linear in between.
            let quarter = axis(lo + (hi - lo) / 4, lo, hi).normalized();
            assert!((quarter + 0.5).abs() < 0.01, "{quarter}");
        }
        assert_eq!(axis(400, 0, 255).normalized(), 1.0, "a value past the end is clamped");
        assert_eq!(axis(7, 5, 5).normalized(), 0.0, "an empty range reads centred");
    }

    #[test]
    fn the_left_stick_pushed_away_from_the_user_is_forward_and_buttons_map_by_name() {
        let centred = axis(128, 0, 255);
        let pad = RawPad {
            left_x: axis(255, 0, 255),
            left_y: axis(0, 0, 255),
            right_x: axis(0, 0, 255),
            l1: true,
            east: false,
        };
        let state = joystick_state(&pad);
        assert!(state.connected);
        assert_eq!((state.left_x, state.left_y, state.right_x), (1.0, 1.0, -1.0));
        assert!(state.deadman && !state.stop);
        let pulled = joystick_state(&RawPad {
            left_y: axis(255, 0, 255),
            l1: false,
            east: true,
            left_x: centred,
            right_x: centred,
        });
        assert_eq!(pulled.left_y, -1.0);
        assert!(!pulled.deadman && pulled.stop);
    }

    #[test]
    fn only_a_device_with_the_sticks_and_buttons_is_a_gamepad() {
        let all_keys = |_: KeyCode| true;
        let all_axes = |_: AbsoluteAxisCode| true;
        assert!(is_gamepad(all_keys, all_axes));
        // A keyboard (keys, no sticks), a mouse, a pad without the right stick.
        assert!(!is_gamepad(all_keys, |_| false));
        assert!(!is_gamepad(|k| k == KeyCode::BTN_LEFT, all_axes));
        assert!(!is_gamepad(all_keys, |a| a != AbsoluteAxisCode::ABS_RX));
        assert!(!is_gamepad(|k| k != KeyCode::BTN_TL, all_axes), "no deadman button");
    }

    #[test]
    fn event_numbers_come_from_the_device_path() {
        assert_eq!(event_number(Path::new("/dev/input/event12")), Some(12));
        assert_eq!(event_number(Path::new("/dev/input/mouse0")), None);
        assert_eq!(event_number(Path::new("/dev/input/eventx")), None);
    }

    #[test]
    fn no_input_folder_and_no_gamepad_in_it_are_told_apart() {
        let dir = std::env::temp_dir().join(format!("tandem-gamepad-{}", std::process::id()));
        let missing = EvdevJoystick::open_in(&dir, None).err().expect("no folder, no gamepad");
        assert!(matches!(missing, GamepadError::NoInputDir { .. }), "{missing}");
        assert!(missing.to_string().contains("cannot list"), "{missing}");
        // A folder whose "event" files are not event devices (a regular file's ioctl fails).
        std::fs::create_dir_all(&dir).unwrap();
        std::fs::write(dir.join("event0"), b"not a device").unwrap();
        let none = EvdevJoystick::open_in(&dir, Some(0)).err().expect("no event device");
        std::fs::remove_dir_all(&dir).unwrap();
        assert!(matches!(none, GamepadError::NoneConnected), "{none}");
    }
}
