//! The leader's own robot, a Go2 under its vendor's controller (sport mode), carrying the rod's
//! other end (`tandem-leader run --go2 --iface IFACE`): the source's velocity goes to the
//! robot's sport service over DDS, on the robot's wired interface only, and the robot's own
//! estimate of its state comes back as the leader's pose.
//!
//! - **Opening** ([`VendorGo2::open`]): a vendor mode must be active, since only then does the
//!   sport service walk the robot. The motion switcher's CheckMode says which; when none is (a
//!   follower process released the robot, [`go2::MOTION_SWITCHER_RELEASE_MODE`]), SelectMode
//!   `normal`, then CheckMode until it is active. Then a StopMove call: the sport service
//!   answers before the robot is asked to walk, and the first Move finds its request writer
//!   matched.
//! - **Each command tick** ([`VendorGo2::command`]): one sport Move, written without waiting
//!   for an answer ([`RpcClient::send`]): at the command rate a lost Move is made good by the
//!   next, and a wait would hold the tick and the follower's heartbeats with it. A command that
//!   is not finite is never sent: StopMove instead ([`sport_request`]).
//! - **Every exit** ([`VendorGo2::stop`], and dropping the robot for an exit that skips it):
//!   StopMove as a call that waits briefly for its answer. The robot stops walking and stays
//!   standing under its controller; it is never damped or laid down from here.
//! - **The pose** ([`VendorGo2::latest_state`], [`odometry`]): `rt/sportmodestate` read
//!   BEST_EFFORT, the newest state at each tick as `nav_msgs/Odometry`.

use std::time::{Duration, Instant};
use tandem_shared::command::VelocityCommand;
use tandem_shared::dds::{
    DdsConfig, DdsError, Participant, Reader, RpcClient, RpcError, motion_switcher_mode,
    sport_request,
};
use tandem_shared::go2;
use tandem_shared::msg::builtin_interfaces::Time;
use tandem_shared::msg::geometry_msgs::{
    Point, Pose, PoseWithCovariance, Quaternion, Twist, TwistWithCovariance, Vector3,
};
use tandem_shared::msg::nav_msgs::Odometry;
use tandem_shared::msg::std_msgs::Header;
use tandem_shared::msg::unitree_go::SportModeState;

/// Where the Go2 is.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Go2Options {
    /// The network interface wired to the robot (DDS uses this one only).
    pub interface: String,
    /// The DDS domain: 0 on a real robot.
    pub domain: u16,
}

/// Why the Go2 cannot be driven, or could not be stopped.
#[derive(Debug, thiserror::Error)]
pub enum Go2Error {
    /// DDS could not start, or a request could not be written.
    #[error(transparent)]
    Dds(#[from] DdsError),
    /// A service call failed: no answer in time, an error status, or an answer that does not
    /// parse.
    #[error("{call} on the Go2 (DDS domain {domain} via {interface}): {source}")]
    Call {
        /// The service and the call, e.g. "motion switcher CheckMode".
        call: &'static str,
        /// The interface.
        interface: String,
        /// The domain.
        domain: u16,
        /// Why it failed.
        source: RpcError,
    },
    /// The motion switcher answered, but no vendor mode became active.
    #[error(
        "no vendor mode active on the Go2 {timeout_s} s after the motion switcher's SelectMode normal"
    )]
    NoVendorMode {
        /// How long it waited [s].
        timeout_s: f64,
    },
}

/// How long one call waits for its answer; the first also waits for discovery.
const CALL_TIMEOUT: Duration = Duration::from_secs(2);
/// How long the final StopMove waits: short, so that an unanswered one does not hold the exit.
const STOP_TIMEOUT: Duration = Duration::from_secs(1);
/// How long the motion switcher may take to activate `normal` after SelectMode.
const SELECT_TIMEOUT: Duration = Duration::from_secs(10);
/// Between two CheckModes while waiting for the mode.
const CHECK_PERIOD: Duration = Duration::from_millis(200);

/// A Go2 walked by its vendor's controller.
pub struct VendorGo2 {
    options: Go2Options,
    sport: RpcClient,
    states: Reader<SportModeState>,
    /// Whether StopMove was called after the last Move, so that dropping need not call it.
    stopped: bool,
    // Last: the reader and writers above must go before their participant.
    _participant: Participant,
}

impl VendorGo2 {
    /// Joins the robot's DDS domain on its interface, makes sure a vendor mode is active, and
    /// stops the robot (module doc). An error names the call that was not answered.
    pub fn open(options: &Go2Options) -> Result<Self, Go2Error> {
        let participant = Participant::new(&DdsConfig {
            domain: options.domain,
            interface: Some(options.interface.clone()),
        })?;
        let fail = |call| call_failed(options, call);
        let mut switcher = RpcClient::new(&participant, go2::MOTION_SWITCHER_SERVICE)?;
        let check = "motion switcher CheckMode";
        if motion_switcher_mode(&mut switcher).map_err(fail(check))?.is_empty() {
            switcher
                .call(go2::MOTION_SWITCHER_SELECT_MODE, r#"{"name":"normal"}"#, CALL_TIMEOUT)
                .map_err(fail("motion switcher SelectMode normal"))?;
            let deadline = Instant::now() + SELECT_TIMEOUT;
            while motion_switcher_mode(&mut switcher).map_err(fail(check))?.is_empty() {
                if Instant::now() >= deadline {
                    return Err(Go2Error::NoVendorMode { timeout_s: SELECT_TIMEOUT.as_secs_f64() });
                }
                std::thread::sleep(CHECK_PERIOD);
            }
        }
        drop(switcher);
        let mut sport = RpcClient::new(&participant, go2::SPORT_SERVICE)?;
        sport.call(go2::SPORT_STOP_MOVE, "{}", CALL_TIMEOUT).map_err(fail("sport StopMove"))?;
        let states = participant.reader(go2::SPORT_MODE_STATE_TOPIC)?;
        Ok(Self {
            options: options.clone(),
            sport,
            states,
            stopped: true,
            _participant: participant,
        })
    }

    /// Sends `command` (the robot's base frame) as one sport request, without waiting:
    /// [`sport_request`].
    pub fn command(&mut self, command: VelocityCommand) -> Result<(), Go2Error> {
        let (api_id, parameter) = sport_request(command);
        self.stopped = false;
        Ok(self.sport.send(api_id, &parameter)?)
    }

    /// Stops the robot (StopMove, waiting at most a second for the answer): it stays standing
    /// under its controller.
    pub fn stop(&mut self) -> Result<(), Go2Error> {
        // Once, answered or not: dropping the robot after a failed stop would only wait again.
        self.stopped = true;
        self.sport
            .call(go2::SPORT_STOP_MOVE, "{}", STOP_TIMEOUT)
            .map_err(call_failed(&self.options, "sport StopMove"))?;
        Ok(())
    }

    /// The newest `rt/sportmodestate` since the last call, if one came.
    pub fn latest_state(&mut self) -> Result<Option<SportModeState>, Go2Error> {
        let mut latest = None;
        loop {
            match self.states.take() {
                Ok(Some(state)) => latest = Some(state),
                Ok(None) => return Ok(latest),
                // A sample that does not decode is not a state; the next one may be.
                Err(DdsError::Decode { .. }) => {}
                Err(error) => return Err(error.into()),
            }
        }
    }
}

impl Drop for VendorGo2 {
    /// Stops the robot on an exit that did not ([`VendorGo2::stop`]): an early return, a panic.
    fn drop(&mut self) {
        if !self.stopped {
            let _ = self.stop();
        }
    }
}

/// The error of `call` to the robot of `options`.
fn call_failed(options: &Go2Options, call: &'static str) -> impl FnOnce(RpcError) -> Go2Error {
    let (interface, domain) = (options.interface.clone(), options.domain);
    move |source| Go2Error::Call { call, interface, domain, source }
}

/// The robot's state as odometry stamped `time_s` (the leader's clock, which its follower
/// shares; the state's own stamp is the robot's): frame `odom`, child `base`. The pose is the
/// estimated position and the IMU's orientation (w first on the wire). The state's velocity is
/// in the world frame and Odometry's twist in the child frame, so it is rotated into the base
/// frame; the angular twist is the yaw rate alone (a walking leader is planar). No covariance
/// is known: it stays zero. `None` when the quaternion is not an orientation (zero or not
/// finite).
pub fn odometry(state: &SportModeState, time_s: f64) -> Option<Odometry> {
    let [w, x, y, z] = state.imu_state.quaternion.map(f64::from);
    let norm = (w * w + x * x + y * y + z * z).sqrt();
    if !norm.is_finite() || norm < 1e-6 {
        return None;
    }
    let q = [w / norm, x / norm, y / norm, z / norm];
    let [px, py, pz] = state.position.map(f64::from);
    let [vx, vy, vz] = into_body(q, state.velocity.map(f64::from));
    Some(Odometry {
        header: Header::new(Time::from_seconds(time_s), "odom"),
        child_frame_id: "base".to_owned(),
        pose: PoseWithCovariance {
            pose: Pose {
                position: Point { x: px, y: py, z: pz },
                orientation: Quaternion { x: q[1], y: q[2], z: q[3], w: q[0] },
            },
            covariance: [0.0; 36],
        },
        twist: TwistWithCovariance {
            twist: Twist {
                linear: Vector3 { x: vx, y: vy, z: vz },
                angular: Vector3 { x: 0.0, y: 0.0, z: f64::from(state.yaw_speed) },
            },
            covariance: [0.0; 36],
        },
    })
}

/// `v` (world frame) in the base frame of orientation `q` (unit, w first, base to world): the
/// rotation by q's conjugate, v + 2 u × (u × v − w v) with u = −(x, y, z).
fn into_body(q: [f64; 4], v: [f64; 3]) -> [f64; 3] {
    let (w, u) = (q[0], [-q[1], -q[2], -q[3]]);
    let cross = |a: [f64; 3], b: [f64; 3]| {
        [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]]
    };
    let uv = cross(u, v);
    let t = [uv[0] + w * v[0], uv[1] + w * v[1], uv[2] + w * v[2]];
    let ut = cross(u, t);
    [v[0] + 2.0 * ut[0], v[1] + 2.0 * ut[1], v[2] + 2.0 * ut[2]]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_command_that_is_not_finite_is_a_stop_move() {
        let (api_id, parameter) =
            sport_request(VelocityCommand { vx: 0.4, vy: -0.1, yaw_rate: 0.25 });
        assert_eq!(api_id, go2::SPORT_MOVE);
        let json: serde_json::Value = serde_json::from_str(&parameter).unwrap();
        assert_eq!(json, serde_json::json!({ "x": 0.4, "y": -0.1, "z": 0.25 }));
        for bad in [
            VelocityCommand { vx: f64::NAN, ..VelocityCommand::STOP },
            VelocityCommand { vy: f64::INFINITY, ..VelocityCommand::STOP },
            VelocityCommand { yaw_rate: f64::NEG_INFINITY, ..VelocityCommand::STOP },
        ] {
            assert_eq!(sport_request(bad), (go2::SPORT_STOP_MOVE, "{}".to_owned()), "{bad:?}");
        }
    }

    #[test]
    fn the_state_becomes_odometry_with_the_twist_in_the_base_frame() {
        // Yawed 90° left and pitched: world +y is the base's +x.
        let (half_yaw, half_pitch) = (std::f64::consts::FRAC_PI_4, 0.1_f64);
        let (cy, sy, cp, sp) = (half_yaw.cos(), half_yaw.sin(), half_pitch.cos(), half_pitch.sin());
        // q = yaw · pitch, w first.
        let q = [cy * cp, -sy * sp, cy * sp, sy * cp];
        let mut state = SportModeState::default();
        state.imu_state.quaternion = q.map(|c| c as f32);
        state.position = [1.0, -2.0, 0.3];
        state.velocity = [0.0, 0.5, 0.0];
        state.yaw_speed = 0.2;
        let odometry = odometry(&state, 12.5).unwrap();
        assert_eq!(odometry.header.frame_id, "odom");
        assert_eq!(odometry.child_frame_id, "base");
        assert_eq!(odometry.header.stamp.to_seconds(), 12.5);
        let p = odometry.pose.pose.position;
        assert_eq!([p.x, p.y, p.z], [1.0, -2.0, f64::from(0.3_f32)]);
        let o = odometry.pose.pose.orientation;
        for (got, want) in [o.w, o.x, o.y, o.z].into_iter().zip(q) {
            assert!((got - want).abs() < 1e-6, "{o:?} against {q:?}");
        }
        // The base's x (world +y after the yaw) pitched by 0.2 rad: 0.5 cos 0.2 along x, and
        // 0.5 sin 0.2 along the base's z.
        let v = odometry.twist.twist.linear;
        let (pitch, speed) = (2.0 * half_pitch, 0.5);
        let want = [speed * pitch.cos(), 0.0, speed * pitch.sin()];
        for (got, want) in [v.x, v.y, v.z].into_iter().zip(want) {
            assert!((got - want).abs() < 1e-6, "{v:?} against {want:?}");
        }
        assert_eq!(odometry.twist.twist.angular.z, f64::from(0.2_f32));
        // A state before the IMU's first estimate has no orientation.
        assert!(super::odometry(&SportModeState::default(), 0.0).is_none());
    }

    #[test]
    fn a_yaw_turns_a_vector_into_the_base_frame_and_no_rotation_leaves_it() {
        assert_eq!(into_body([1.0, 0.0, 0.0, 0.0], [0.1, 0.2, 0.3]), [0.1, 0.2, 0.3]);
        // Yawed 90° left: world +x is the base's −y.
        let h = std::f64::consts::FRAC_1_SQRT_2;
        let v = into_body([h, 0.0, 0.0, h], [1.0, 0.0, 0.0]);
        assert!((v[0]).abs() < 1e-12 && (v[1] + 1.0).abs() < 1e-12 && v[2].abs() < 1e-12, "{v:?}");
    }
}
