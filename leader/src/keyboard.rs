//! A keyboard leader in a terminal: keys step the command, as ROS's teleop_twist_keyboard does.
//!
//! A terminal reports key presses (and the auto-repeat of a held key) but never releases, so
//! hold-to-move would have to guess a release from a pause in the repeats, whose delay differs
//! between terminals and users; a robot that lurches when the guess is wrong is worse than one
//! that needs a key to stop. So each press moves one axis one step (a fifth of its limit, so five
//! presses reach full speed), clamped at the limit; the command holds until changed, and space
//! stops everything. Optionally, [`KeyboardTeleop::with_idle_stop`] stops the follower when no
//! key has come for a while, for an operator who may walk away from the keyboard.
//!
//! | keys | does |
//! |---|---|
//! | W / ↑, S / ↓ | forward +, − |
//! | A / ←, D / → | left +, − |
//! | Q, E | turn left (counter-clockwise) +, turn right − |
//! | space | stop |
//! | Esc, Ctrl-C | stop and quit |
//!
//! [`KeyboardTeleop`] is the pure state machine; [`KeyboardSource`] feeds it from the terminal,
//! in raw mode (keys arrive without Enter and are not echoed) for as long as it lives.

use crate::joystick::TeleopLimits;
use crate::run::VelocitySource;
use crossterm::event::{Event, KeyCode, KeyEvent, KeyEventKind, KeyModifiers};
use std::io::{IsTerminal, Write};
use std::time::Duration;
use tandem_shared::command::VelocityCommand;

/// Presses of one key from standing to the limit.
pub const STEPS_TO_FULL: i32 = 5;

/// What a key means.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Key {
    /// One step more forward (+vx).
    Forward,
    /// One step more backward (−vx).
    Back,
    /// One step more to the left (+vy).
    Left,
    /// One step more to the right (−vy).
    Right,
    /// One step more counter-clockwise (+yaw rate).
    TurnLeft,
    /// One step more clockwise (−yaw rate).
    TurnRight,
    /// Every axis to zero.
    Stop,
    /// Stop and end the run.
    Quit,
}

/// The meaning of a terminal key event, if it has one (letters in either case).
pub fn key_of(event: &KeyEvent) -> Option<Key> {
    if event.kind == KeyEventKind::Release {
        return None;
    }
    let ctrl = event.modifiers.contains(KeyModifiers::CONTROL);
    Some(match event.code {
        KeyCode::Char('c' | 'C') if ctrl => Key::Quit,
        _ if ctrl => return None,
        KeyCode::Esc => Key::Quit,
        KeyCode::Char(' ') => Key::Stop,
        KeyCode::Up => Key::Forward,
        KeyCode::Down => Key::Back,
        KeyCode::Left => Key::Left,
        KeyCode::Right => Key::Right,
        KeyCode::Char(c) => match c.to_ascii_lowercase() {
            'w' => Key::Forward,
            's' => Key::Back,
            'a' => Key::Left,
            'd' => Key::Right,
            'q' => Key::TurnLeft,
            'e' => Key::TurnRight,
            _ => return None,
        },
        _ => return None,
    })
}

/// The keyboard's state: a step count per axis in [−[`STEPS_TO_FULL`], [`STEPS_TO_FULL`]].
///
/// Counting steps as integers keeps "three up, three down" exactly zero, which summing float
/// increments would not.
#[derive(Debug, Clone, PartialEq)]
pub struct KeyboardTeleop {
    limits: TeleopLimits,
    /// Steps of vx, vy and yaw rate.
    steps: [i32; 3],
    quit: bool,
    idle_stop_s: Option<f64>,
    last_key_s: f64,
}

impl KeyboardTeleop {
    /// Standing, stepping by a fifth of each of `limits`' speeds (their dead zone is unused).
    pub fn new(limits: TeleopLimits) -> Self {
        Self { limits, steps: [0; 3], quit: false, idle_stop_s: None, last_key_s: f64::NAN }
    }

    /// The same, stopping when no key has come for more than `idle_s` seconds.
    pub fn with_idle_stop(self, idle_s: f64) -> Self {
        Self { idle_stop_s: Some(idle_s), ..self }
    }

    /// Takes `key`, pressed at `time_s`.
    pub fn on_key(&mut self, key: Key, time_s: f64) {
        self.last_key_s = time_s;
        let (axis, delta) = match key {
            Key::Forward => (0, 1),
            Key::Back => (0, -1),
            Key::Left => (1, 1),
            Key::Right => (1, -1),
            Key::TurnLeft => (2, 1),
            Key::TurnRight => (2, -1),
            Key::Stop | Key::Quit => {
                self.steps = [0; 3];
                self.quit |= key == Key::Quit;
                return;
            }
        };
        self.steps[axis] = (self.steps[axis] + delta).clamp(-STEPS_TO_FULL, STEPS_TO_FULL);
    }

    /// The command at `time_s`.
    pub fn command(&mut self, time_s: f64) -> VelocityCommand {
        if let Some(idle) = self.idle_stop_s {
            // False for a NaN last key (none yet): that is idle too.
            let recent = time_s - self.last_key_s <= idle;
            if !recent {
                self.steps = [0; 3];
            }
        }
        let [vx, vy, yaw] = self.steps.map(|s| f64::from(s) / f64::from(STEPS_TO_FULL));
        VelocityCommand {
            vx: vx * self.limits.max_vx,
            vy: vy * self.limits.max_vy,
            yaw_rate: yaw * self.limits.max_yaw_rate,
        }
    }

    /// Whether quit was pressed.
    pub fn quit(&self) -> bool {
        self.quit
    }
}

/// Why the keyboard cannot be used.
#[derive(Debug, thiserror::Error)]
pub enum KeyboardError {
    /// Standard input is a pipe or a file: there are no keys to read.
    #[error("--keyboard needs a terminal, but standard input is not one")]
    NotATerminal,
    /// The terminal refused raw mode.
    #[error("cannot put the terminal in raw mode: {0}")]
    RawMode(std::io::Error),
}

/// The terminal in raw mode while this lives; restored on drop, and before a panic's message is
/// printed (so that the message is readable).
pub struct RawTerminal(());

impl RawTerminal {
    /// Puts the terminal on standard input in raw mode.
    pub fn enable() -> Result<Self, KeyboardError> {
        if !std::io::stdin().is_terminal() {
            return Err(KeyboardError::NotATerminal);
        }
        static HOOK: std::sync::Once = std::sync::Once::new();
        HOOK.call_once(|| {
            let previous = std::panic::take_hook();
            std::panic::set_hook(Box::new(move |info| {
                let _ = crossterm::terminal::disable_raw_mode();
                previous(info);
            }));
        });
        crossterm::terminal::enable_raw_mode().map_err(KeyboardError::RawMode)?;
        Ok(Self(()))
    }
}

impl Drop for RawTerminal {
    fn drop(&mut self) {
        let _ = crossterm::terminal::disable_raw_mode();
    }
}

/// The terminal's keys as a [`VelocitySource`]: reads whatever keys are waiting at each command,
/// without blocking, so it needs no thread of its own.
pub struct KeyboardSource {
    teleop: KeyboardTeleop,
    // Dropped last: raw mode ends with the source.
    _terminal: RawTerminal,
}

impl KeyboardSource {
    /// Puts the terminal in raw mode and prints the keys to stderr.
    pub fn new(teleop: KeyboardTeleop) -> Result<Self, KeyboardError> {
        let terminal = RawTerminal::enable()?;
        // Raw mode: a line feed does not return the carriage.
        let mut stderr = std::io::stderr();
        let _ = write!(
            stderr,
            "keyboard: W/S or ↑/↓ forward/back, A/D or ←/→ left/right, Q/E turn, space stop, Esc or Ctrl-C quit\r\n"
        );
        let _ = stderr.flush();
        Ok(Self { teleop, _terminal: terminal })
    }

    /// A terminal that cannot be read any more: stop and quit.
    fn lost(&mut self, err: &std::io::Error) -> VelocityCommand {
        let _ = write!(std::io::stderr(), "\r\nkeyboard: cannot read the terminal: {err}\r\n");
        self.teleop.on_key(Key::Quit, f64::NAN);
        VelocityCommand::STOP
    }
}

impl VelocitySource for KeyboardSource {
    fn command(&mut self, time_s: f64) -> VelocityCommand {
        loop {
            match crossterm::event::poll(Duration::ZERO) {
                Ok(false) => break,
                Ok(true) => match crossterm::event::read() {
                    Ok(Event::Key(event)) => {
                        if let Some(key) = key_of(&event) {
                            self.teleop.on_key(key, time_s);
                        }
                    }
                    Ok(_) => {}
                    Err(err) => return self.lost(&err),
                },
                Err(err) => return self.lost(&err),
            }
        }
        self.teleop.command(time_s)
    }

    fn done(&self, _time_s: f64) -> bool {
        self.teleop.quit()
    }

    fn quit(&self) -> bool {
        self.teleop.quit()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn teleop() -> KeyboardTeleop {
        KeyboardTeleop::new(TeleopLimits::default())
    }

    fn press(teleop: &mut KeyboardTeleop, keys: &[Key]) -> VelocityCommand {
        for (i, key) in keys.iter().enumerate() {
            teleop.on_key(*key, i as f64);
        }
        teleop.command(keys.len() as f64)
    }

    #[test]
    fn it_starts_standing_and_each_press_is_one_step() {
        let mut t = teleop();
        assert_eq!(t.command(0.0), VelocityCommand::STOP);
        let c = press(&mut t, &[Key::Forward]);
        assert_eq!((c.vx, c.vy, c.yaw_rate), (0.1, 0.0, 0.0));
        let c = press(&mut t, &[Key::Left, Key::TurnRight]);
        assert_eq!(c.vx, 0.1);
        assert!(c.vy > 0.0 && c.yaw_rate < 0.0, "{c:?}");
        assert!(!t.quit());
    }

    #[test]
    fn steps_clamp_at_the_limits_and_come_back_to_exactly_zero() {
        let limits = TeleopLimits::default();
        for (up, down, component) in [
            (Key::Forward, Key::Back, 0),
            (Key::Left, Key::Right, 1),
            (Key::TurnLeft, Key::TurnRight, 2),
        ] {
            let max = [limits.max_vx, limits.max_vy, limits.max_yaw_rate][component];
            let get = |c: VelocityCommand| [c.vx, c.vy, c.yaw_rate][component];
            let mut t = teleop();
            let mut previous = 0.0;
            for _ in 0..2 * STEPS_TO_FULL {
                let now = get(press(&mut t, &[up]));
                assert!(now >= previous && now <= max, "{now}");
                previous = now;
            }
            assert_eq!(previous, max);
            let at_zero = get(press(&mut t, &vec![down; STEPS_TO_FULL as usize]));
            assert_eq!(at_zero, 0.0);
            let reverse = get(press(&mut t, &vec![down; 3 * STEPS_TO_FULL as usize]));
            assert_eq!(reverse, -max);
        }
    }

    #[test]
    fn space_stops_and_escape_quits() {
        let mut t = teleop();
        press(&mut t, &[Key::Forward, Key::Left, Key::TurnLeft]);
        assert_eq!(press(&mut t, &[Key::Stop]), VelocityCommand::STOP);
        assert!(!t.quit());
        press(&mut t, &[Key::Forward]);
        assert_eq!(press(&mut t, &[Key::Quit]), VelocityCommand::STOP);
        assert!(t.quit());
    }

    #[test]
    fn the_idle_stop_zeroes_only_after_its_time() {
        let mut t = teleop().with_idle_stop(2.0);
        t.on_key(Key::Forward, 10.0);
        assert_eq!(t.command(12.0).vx, 0.1);
        assert_eq!(t.command(12.5), VelocityCommand::STOP);
        // And stays stopped: the steps are gone, not hidden.
        t.on_key(Key::Left, 13.0);
        assert_eq!(t.command(13.0).vx, 0.0);
        // Without the option the command holds for ever.
        let mut t = teleop();
        t.on_key(Key::Forward, 0.0);
        assert_eq!(t.command(1e6).vx, 0.1);
    }

    #[test]
    fn terminal_keys_map_as_documented() {
        let plain = |code| KeyEvent::new(code, KeyModifiers::NONE);
        let cases = [
            (plain(KeyCode::Char('w')), Some(Key::Forward)),
            (plain(KeyCode::Char('W')), Some(Key::Forward)),
            (plain(KeyCode::Up), Some(Key::Forward)),
            (plain(KeyCode::Char('s')), Some(Key::Back)),
            (plain(KeyCode::Down), Some(Key::Back)),
            (plain(KeyCode::Char('a')), Some(Key::Left)),
            (plain(KeyCode::Left), Some(Key::Left)),
            (plain(KeyCode::Char('d')), Some(Key::Right)),
            (plain(KeyCode::Right), Some(Key::Right)),
            (plain(KeyCode::Char('q')), Some(Key::TurnLeft)),
            (plain(KeyCode::Char('e')), Some(Key::TurnRight)),
            (plain(KeyCode::Char(' ')), Some(Key::Stop)),
            (plain(KeyCode::Esc), Some(Key::Quit)),
            (KeyEvent::new(KeyCode::Char('c'), KeyModifiers::CONTROL), Some(Key::Quit)),
            // Ctrl-W is not W, and a plain C is nothing.
            (KeyEvent::new(KeyCode::Char('w'), KeyModifiers::CONTROL), None),
            (plain(KeyCode::Char('c')), None),
            (plain(KeyCode::Enter), None),
            (
                KeyEvent::new_with_kind(
                    KeyCode::Char('w'),
                    KeyModifiers::NONE,
                    KeyEventKind::Release,
                ),
                None,
            ),
        ];
        for (event, expected) in cases {
            assert_eq!(key_of(&event), expected, "{event:?}");
        }
    }
}
