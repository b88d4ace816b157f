//! A joystick leader: sticks to velocity commands, behind the project's own [`Joystick`] trait so
//! that the mapping is tested without hardware and the gamepad library stays a backend
//! ([`crate::gamepad`]).
//!
//! Axes are as a gamepad reports them, each in [-1, 1]: x positive to the right, y positive
//! forward (pushed away from the user). The mapping to the follower's base frame (x forward,
//! y left, yaw counter-clockwise seen from above, as [`VelocityCommand`]) is
//!
//! vx = max_vx · s(left_y), vy = −max_vy · s(left_x), yaw_rate = −max_yaw_rate · s(right_x)
//!
//! so the left stick forward drives forward, the left stick left drives left, and the right
//! stick left turns left (counter-clockwise). The shaping s(a) with dead zone d is zero for
//! |a| ≤ d and sign(a) (|a| − d) / (1 − d) above it, clamped to [-1, 1]: rescaling after the dead
//! zone keeps the output continuous at its edge (no jump from 0 to d · max) and still reaches the
//! maximum at full deflection. A non-finite axis counts as centred.
//!
//! Deadman: the source commands zero unless the deadman button is held. Letting go stops the
//! follower at once; the stop button, or the gamepad disconnecting, stops it too and latches:
//! motion resumes only after the deadman has been seen released and pressed again, so a pad that
//! reconnects with the button taped down, or a user who hit stop in a hurry, does not restart
//! the robot.

use crate::run::VelocitySource;
use tandem_shared::command::VelocityCommand;

/// One reading of a joystick.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct JoystickState {
    /// Whether the device is there; a disconnected state's other fields are ignored.
    pub connected: bool,
    /// Left stick, positive to the right, in [-1, 1].
    pub left_x: f64,
    /// Left stick, positive forward, in [-1, 1].
    pub left_y: f64,
    /// Right stick, positive to the right, in [-1, 1].
    pub right_x: f64,
    /// The enable (deadman) button is held.
    pub deadman: bool,
    /// The stop button is held.
    pub stop: bool,
}

impl JoystickState {
    /// No device: what a backend reports when its joystick has gone.
    pub const DISCONNECTED: Self = Self {
        connected: false,
        left_x: 0.0,
        left_y: 0.0,
        right_x: 0.0,
        deadman: false,
        stop: false,
    };
}

/// A joystick: something that can be read without blocking.
pub trait Joystick {
    /// The state now; [`JoystickState::DISCONNECTED`] when the device has gone.
    fn poll(&mut self) -> JoystickState;
}

/// Why joystick limits were rejected.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum LimitsError {
    /// A maximum speed is not a finite positive number.
    #[error("{name}: expected a finite value > 0, got {value}")]
    NotPositive {
        /// The limit's name (its command-line flag).
        name: &'static str,
        /// The value given.
        value: f64,
    },
    /// The dead zone is outside [0, 1).
    #[error("--dead-zone: expected 0 ≤ dead zone < 1, got {0}")]
    DeadZone(f64),
}

/// How fast a teleoperated leader (joystick or keyboard) may command the follower.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TeleopLimits {
    /// Forward speed at full deflection [m/s].
    pub max_vx: f64,
    /// Sideways speed at full deflection [m/s].
    pub max_vy: f64,
    /// Yaw rate at full deflection [rad/s].
    pub max_yaw_rate: f64,
    /// Stick deflection, as a fraction of full, that commands nothing (joysticks only).
    pub dead_zone: f64,
}

impl Default for TeleopLimits {
    /// Speeds a Go2 follower carrying with a partner handles comfortably; a dead zone wider than
    /// a worn stick's rest position.
    fn default() -> Self {
        Self { max_vx: 0.5, max_vy: 0.3, max_yaw_rate: 1.0, dead_zone: 0.1 }
    }
}

impl TeleopLimits {
    /// Checks every limit: speeds finite and positive, the dead zone in [0, 1).
    pub fn validate(&self) -> Result<(), LimitsError> {
        for (name, value) in [
            ("--max-vx", self.max_vx),
            ("--max-vy", self.max_vy),
            ("--max-yaw-rate", self.max_yaw_rate),
        ] {
            if !(value.is_finite() && value > 0.0) {
                return Err(LimitsError::NotPositive { name, value });
            }
        }
        // Written so that NaN fails too.
        if !(self.dead_zone >= 0.0 && self.dead_zone < 1.0) {
            return Err(LimitsError::DeadZone(self.dead_zone));
        }
        Ok(())
    }
}

/// The shaped deflection of one axis in [-1, 1]: zero in the dead zone, rescaled outside it (the
/// module's s(a)); zero for a non-finite axis.
pub fn shape_axis(axis: f64, dead_zone: f64) -> f64 {
    if !axis.is_finite() {
        return 0.0;
    }
    let a = axis.clamp(-1.0, 1.0);
    if a.abs() <= dead_zone {
        return 0.0;
    }
    (a.signum() * (a.abs() - dead_zone) / (1.0 - dead_zone)).clamp(-1.0, 1.0)
}

/// The command for the sticks of `state` within `limits`, ignoring the buttons.
pub fn sticks_to_command(state: &JoystickState, limits: &TeleopLimits) -> VelocityCommand {
    let s = |axis| shape_axis(axis, limits.dead_zone);
    // Add 0.0 to turn the -0.0 of a negated centred stick into +0.0.
    VelocityCommand {
        vx: limits.max_vx * s(state.left_y) + 0.0,
        vy: -limits.max_vy * s(state.left_x) + 0.0,
        yaw_rate: -limits.max_yaw_rate * s(state.right_x) + 0.0,
    }
}

/// A joystick as a [`VelocitySource`], with the deadman and stop latch of the module's doc.
pub struct JoystickSource<J> {
    joystick: J,
    limits: TeleopLimits,
    /// Stopped by the stop button or a disconnect, until the deadman is seen released.
    latched: bool,
}

impl<J: Joystick> JoystickSource<J> {
    /// A source reading `joystick`, commanding within `limits` (validated).
    pub fn new(joystick: J, limits: TeleopLimits) -> Result<Self, LimitsError> {
        limits.validate()?;
        Ok(Self { joystick, limits, latched: false })
    }

    /// The command for `state`, updating the latch.
    fn apply(&mut self, state: JoystickState) -> VelocityCommand {
        if !state.connected || state.stop {
            self.latched = true;
            return VelocityCommand::STOP;
        }
        if !state.deadman {
            self.latched = false;
            return VelocityCommand::STOP;
        }
        if self.latched {
            return VelocityCommand::STOP;
        }
        sticks_to_command(&state, &self.limits)
    }
}

impl<J: Joystick> VelocitySource for JoystickSource<J> {
    fn command(&mut self, _time_s: f64) -> VelocityCommand {
        let state = self.joystick.poll();
        self.apply(state)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A joystick that replays the states it is given.
    struct Scripted(Vec<JoystickState>);

    impl Joystick for Scripted {
        fn poll(&mut self) -> JoystickState {
            if self.0.is_empty() { JoystickState::DISCONNECTED } else { self.0.remove(0) }
        }
    }

    fn held(left_x: f64, left_y: f64, right_x: f64) -> JoystickState {
        JoystickState { connected: true, left_x, left_y, right_x, deadman: true, stop: false }
    }

    fn command_for(states: Vec<JoystickState>) -> Vec<VelocityCommand> {
        let n = states.len();
        let mut source = JoystickSource::new(Scripted(states), TeleopLimits::default()).unwrap();
        (0..n).map(|i| source.command(i as f64)).collect()
    }

    /// Deflections from -1.2 to 1.2 (past the ends, as a badly calibrated pad reports).
    fn sweep() -> impl Iterator<Item = f64> {
        (-1200..=1200).map(|i| f64::from(i) / 1000.0)
    }

    #[test]
    fn the_dead_zone_gives_exactly_zero() {
        for dead_zone in [0.0, 0.05, 0.1, 0.5] {
            for a in sweep().filter(|a| a.abs() <= dead_zone) {
                assert_eq!(shape_axis(a, dead_zone), 0.0, "a = {a}, dead zone {dead_zone}");
            }
        }
        let limits = TeleopLimits::default();
        let c = sticks_to_command(&held(0.09, -0.1, 0.0999), &limits);
        assert_eq!(c, VelocityCommand::STOP);
        // Positive zero too, so that the printed command shows no "-0.00".
        assert!(c.vy.is_sign_positive() && c.yaw_rate.is_sign_positive());
    }

    #[test]
    fn shaping_is_continuous_at_the_edge_of_the_dead_zone() {
        for dead_zone in [0.05, 0.1, 0.3] {
            for sign in [-1.0, 1.0] {
                let just_outside = shape_axis(sign * (dead_zone + 1e-9), dead_zone);
                assert!(just_outside.abs() < 1e-8, "{just_outside}");
                assert_eq!(just_outside.signum(), sign);
            }
        }
    }

    #[test]
    fn shaping_is_monotonic_odd_and_saturates() {
        let dead_zone = 0.1;
        let values: Vec<f64> = sweep().map(|a| shape_axis(a, dead_zone)).collect();
        assert!(values.windows(2).all(|w| w[0] <= w[1]));
        for a in sweep() {
            assert_eq!(shape_axis(-a, dead_zone), -shape_axis(a, dead_zone), "a = {a}");
            assert!(shape_axis(a, dead_zone).abs() <= 1.0);
        }
        assert_eq!(shape_axis(1.0, dead_zone), 1.0);
        assert_eq!(shape_axis(1.2, dead_zone), 1.0);
        assert_eq!(shape_axis(-1.0, dead_zone), -1.0);
        // Strictly increasing outside the dead zone: every deflection means something.
        let outside: Vec<f64> = sweep()
            .filter(|a| *a > dead_zone && *a <= 1.0)
            .map(|a| shape_axis(a, dead_zone))
            .collect();
        assert!(outside.windows(2).all(|w| w[0] < w[1]));
    }

    #[test]
    fn full_deflection_commands_exactly_the_limits() {
        let limits = TeleopLimits { max_vx: 0.7, max_vy: 0.2, max_yaw_rate: 1.5, dead_zone: 0.1 };
        let c = sticks_to_command(&held(1.0, 1.0, 1.0), &limits);
        assert_eq!((c.vx, c.vy, c.yaw_rate), (0.7, -0.2, -1.5));
        let c = sticks_to_command(&held(-3.0, -3.0, -3.0), &limits);
        assert_eq!((c.vx, c.vy, c.yaw_rate), (-0.7, 0.2, 1.5));
    }

    #[test]
    fn sign_conventions_forward_left_and_counter_clockwise_are_positive() {
        let limits = TeleopLimits::default();
        let forward = sticks_to_command(&held(0.0, 0.8, 0.0), &limits);
        assert!(forward.vx > 0.0 && forward.vy == 0.0 && forward.yaw_rate == 0.0, "{forward:?}");
        let left = sticks_to_command(&held(-0.8, 0.0, 0.0), &limits);
        assert!(left.vy > 0.0 && left.vx == 0.0 && left.yaw_rate == 0.0, "{left:?}");
        let turn_left = sticks_to_command(&held(0.0, 0.0, -0.8), &limits);
        assert!(turn_left.yaw_rate > 0.0 && turn_left.vx == 0.0, "{turn_left:?}");
    }

    #[test]
    fn non_finite_axes_command_zero_on_that_axis_only() {
        let limits = TeleopLimits::default();
        for bad in [f64::NAN, f64::INFINITY, f64::NEG_INFINITY] {
            let c = sticks_to_command(&held(bad, 1.0, bad), &limits);
            assert!(c.is_finite(), "{c:?}");
            assert_eq!((c.vx, c.vy, c.yaw_rate), (0.5, 0.0, 0.0));
            let c = command_for(vec![held(bad, bad, bad)])[0];
            assert_eq!(c, VelocityCommand::STOP);
        }
    }

    #[test]
    fn without_the_deadman_the_command_is_zero() {
        let released = JoystickState { deadman: false, ..held(1.0, 1.0, 1.0) };
        let commands = command_for(vec![released, held(1.0, 1.0, 1.0), released]);
        assert_eq!(commands[0], VelocityCommand::STOP);
        assert_ne!(commands[1], VelocityCommand::STOP);
        assert_eq!(commands[2], VelocityCommand::STOP);
    }

    #[test]
    fn stop_and_disconnect_latch_until_the_deadman_is_released() {
        let go = held(0.0, 1.0, 0.0);
        let stop = JoystickState { stop: true, ..go };
        let released = JoystickState { deadman: false, ..go };
        for interruption in [stop, JoystickState::DISCONNECTED] {
            let commands = command_for(vec![go, interruption, go, go, released, go]);
            let moving: Vec<bool> = commands.iter().map(|c| *c != VelocityCommand::STOP).collect();
            assert_eq!(moving, [true, false, false, false, false, true], "{interruption:?}");
        }
    }

    #[test]
    fn bad_limits_are_rejected_by_name() {
        let ok = TeleopLimits::default();
        assert_eq!(ok.validate(), Ok(()));
        for (limits, expected) in [
            (TeleopLimits { max_vx: 0.0, ..ok }, "--max-vx"),
            (TeleopLimits { max_vy: -0.1, ..ok }, "--max-vy"),
            (TeleopLimits { max_yaw_rate: f64::NAN, ..ok }, "--max-yaw-rate"),
            (TeleopLimits { max_vx: f64::INFINITY, ..ok }, "--max-vx"),
            (TeleopLimits { dead_zone: 1.0, ..ok }, "--dead-zone"),
            (TeleopLimits { dead_zone: f64::NAN, ..ok }, "--dead-zone"),
        ] {
            let err = limits.validate().unwrap_err().to_string();
            assert!(err.starts_with(expected), "{expected}: {err}");
            assert!(JoystickSource::new(Scripted(Vec::new()), limits).is_err());
        }
    }
}
