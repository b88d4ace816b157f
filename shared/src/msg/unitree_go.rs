//! `unitree_go`: the Unitree Go2's low-level messages (motor commands and state, IMU, battery,
//! remote, sport-mode estimate), laid out as the Go2 SDK's IDL defines them.
//!
//! Field order and primitive types are the SDK's, which the ROS 2 `.msg` files of Unitree's ROS 2
//! package repeat, with two exceptions where the SDK wins:
//!
//! * the SDK writes `uint8` where the `.msg` files write `int8` (the temperatures, `bq_ntc`,
//!   `mcu_ntc`). The bytes are the same, but a peer that compares type information (CycloneDDS
//!   0.10 with XTypes, the robot's DDS) would not match a type that says `int8`, so these are
//!   `u8` here and `uint8` in the definitions;
//! * [`SportModeState`] ends with `path_point`, which the SDK has and the `.msg` file lacks.
//!
//! What the fields mean to the robot (sentinels, the CRC, the motor order, the remote's bytes)
//! is in [`crate::go2`]. Like the ROS 2 defaults of the `.msg` files, every [`Default`] here is
//! all zeros.

use super::{Definition, Message};
use crate::cdr::{CdrError, CdrReader, CdrWriter};

/// Writes each message of a fixed array of structs (`T[N]`: the elements, with no count).
fn write_each<M: Message>(items: &[M], w: &mut CdrWriter) {
    for item in items {
        item.write(w);
    }
}

/// Reads a fixed array of `N` structs.
fn read_each<M: Message + Copy + Default, const N: usize>(
    r: &mut CdrReader<'_>,
) -> Result<[M; N], CdrError> {
    let mut items = [M::default(); N];
    for item in &mut items {
        *item = M::read(r)?;
    }
    Ok(items)
}

/// `unitree_go/msg/MotorCmd`: the command to one motor. The motor applies
/// τ = `tau` + `kp` · (`q` − q_measured) + `kd` · (`dq` − dq_measured).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct MotorCmd {
    /// [`crate::go2::MODE_SERVO`] to enable the motor, [`crate::go2::MODE_PASSIVE`] to stop it.
    pub mode: u8,
    /// Target position \[rad\], or [`crate::go2::POS_STOP_F`] for none.
    pub q: f32,
    /// Target velocity [rad/s], or [`crate::go2::VEL_STOP_F`] for none.
    pub dq: f32,
    /// Feed-forward torque [N m].
    pub tau: f32,
    /// Position stiffness [N m/rad].
    pub kp: f32,
    /// Velocity gain [N m s/rad].
    pub kd: f32,
    /// Reserved.
    pub reserve: [u32; 3],
}

impl Message for MotorCmd {
    const TYPE: &'static str = "unitree_go/msg/MotorCmd";
    const DEFINITION: &'static str = "uint8 mode\nfloat32 q\nfloat32 dq\nfloat32 tau\n\
                                      float32 kp\nfloat32 kd\nuint32[3] reserve\n";
    const FIELD_TYPES: &'static [Definition] = &[];

    fn write(&self, w: &mut CdrWriter) {
        w.write(self.mode);
        w.write_array(&[self.q, self.dq, self.tau, self.kp, self.kd]);
        w.write_array(&self.reserve);
    }

    fn read(r: &mut CdrReader<'_>) -> Result<Self, CdrError> {
        let mode = r.read()?;
        let [q, dq, tau, kp, kd] = r.read_array()?;
        Ok(Self { mode, q, dq, tau, kp, kd, reserve: r.read_array()? })
    }
}

/// `unitree_go/msg/BmsCmd`: the command to the battery management system.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct BmsCmd {
    /// 0xA5 to switch the battery off, by a comment in Unitree's ROS 2 example.
    pub off: u8,
    /// Reserved.
    pub reserve: [u8; 3],
}

impl Message for BmsCmd {
    const TYPE: &'static str = "unitree_go/msg/BmsCmd";
    const DEFINITION: &'static str = "uint8 off\nuint8[3] reserve\n";
    const FIELD_TYPES: &'static [Definition] = &[];

    fn write(&self, w: &mut CdrWriter) {
        w.write(self.off);
        w.write_array(&self.reserve);
    }

    fn read(r: &mut CdrReader<'_>) -> Result<Self, CdrError> {
        Ok(Self { off: r.read()?, reserve: r.read_array()? })
    }
}

/// `unitree_go/msg/LowCmd`, DDS topic `rt/lowcmd`: one command to every motor, sent to the robot
/// at up to 500 Hz. The robot drops a command whose [`LowCmd::crc`] is wrong; see
/// [`LowCmd::sign`] and, for the command the SDK starts from, [`LowCmd::new`].
#[derive(Debug, Clone, PartialEq)]
pub struct LowCmd {
    /// [`crate::go2::HEAD`].
    pub head: [u8; 2],
    /// [`crate::go2::LEVEL_LOW`] for low-level control.
    pub level_flag: u8,
    /// Reserved.
    pub frame_reserve: u8,
    /// Serial number.
    pub sn: [u32; 2],
    /// Version.
    pub version: [u32; 2],
    /// Bandwidth.
    pub bandwidth: u16,
    /// One command per motor slot, in the SDK's motor order ([`crate::go2::sdk_slot`]); slots
    /// 12–19 are unused on the Go2.
    pub motor_cmd: [MotorCmd; 20],
    /// The battery command.
    pub bms_cmd: BmsCmd,
    /// The remote's raw bytes (unused in a command).
    pub wireless_remote: [u8; 40],
    /// LEDs.
    pub led: [u8; 12],
    /// Fans.
    pub fan: [u8; 2],
    /// GPIO; the SDK's examples send 0.
    pub gpio: u8,
    /// Reserved.
    pub reserve: u32,
    /// The CRC of the rest of the command, [`LowCmd::compute_crc`].
    pub crc: u32,
}

impl Default for LowCmd {
    fn default() -> Self {
        Self {
            head: [0; 2],
            level_flag: 0,
            frame_reserve: 0,
            sn: [0; 2],
            version: [0; 2],
            bandwidth: 0,
            motor_cmd: [MotorCmd::default(); 20],
            bms_cmd: BmsCmd::default(),
            wireless_remote: [0; 40],
            led: [0; 12],
            fan: [0; 2],
            gpio: 0,
            reserve: 0,
            crc: 0,
        }
    }
}

impl Message for LowCmd {
    const TYPE: &'static str = "unitree_go/msg/LowCmd";
    const DEFINITION: &'static str = "uint8[2] head\nuint8 level_flag\nuint8 frame_reserve\n\
                                      uint32[2] sn\nuint32[2] version\nuint16 bandwidth\n\
                                      MotorCmd[20] motor_cmd\nBmsCmd bms_cmd\n\
                                      uint8[40] wireless_remote\nuint8[12] led\nuint8[2] fan\n\
                                      uint8 gpio\nuint32 reserve\nuint32 crc\n";
    const FIELD_TYPES: &'static [Definition] =
        &[Definition::of::<MotorCmd>(), Definition::of::<BmsCmd>()];

    fn write(&self, w: &mut CdrWriter) {
        w.write_array(&self.head);
        w.write(self.level_flag);
        w.write(self.frame_reserve);
        w.write_array(&self.sn);
        w.write_array(&self.version);
        w.write(self.bandwidth);
        write_each(&self.motor_cmd, w);
        self.bms_cmd.write(w);
        w.write_array(&self.wireless_remote);
        w.write_array(&self.led);
        w.write_array(&self.fan);
        w.write(self.gpio);
        w.write(self.reserve);
        w.write(self.crc);
    }

    fn read(r: &mut CdrReader<'_>) -> Result<Self, CdrError> {
        Ok(Self {
            head: r.read_array()?,
            level_flag: r.read()?,
            frame_reserve: r.read()?,
            sn: r.read_array()?,
            version: r.read_array()?,
            bandwidth: r.read()?,
            motor_cmd: read_each(r)?,
            bms_cmd: BmsCmd::read(r)?,
            wireless_remote: r.read_array()?,
            led: r.read_array()?,
            fan: r.read_array()?,
            gpio: r.read()?,
            reserve: r.read()?,
            crc: r.read()?,
        })
    }
}

/// `unitree_go/msg/IMUState`: the trunk IMU's reading.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct ImuState {
    /// Orientation as w, x, y, z (w first).
    pub quaternion: [f32; 4],
    /// Angular velocity [rad/s].
    pub gyroscope: [f32; 3],
    /// Linear acceleration [m/s²].
    pub accelerometer: [f32; 3],
    /// Roll, pitch, yaw \[rad\].
    pub rpy: [f32; 3],
    /// Temperature; `uint8` as in the SDK (see the module documentation).
    pub temperature: u8,
}

impl Message for ImuState {
    const TYPE: &'static str = "unitree_go/msg/IMUState";
    const DEFINITION: &'static str = "float32[4] quaternion\nfloat32[3] gyroscope\n\
                                      float32[3] accelerometer\nfloat32[3] rpy\n\
                                      uint8 temperature\n";
    const FIELD_TYPES: &'static [Definition] = &[];

    fn write(&self, w: &mut CdrWriter) {
        w.write_array(&self.quaternion);
        w.write_array(&self.gyroscope);
        w.write_array(&self.accelerometer);
        w.write_array(&self.rpy);
        w.write(self.temperature);
    }

    fn read(r: &mut CdrReader<'_>) -> Result<Self, CdrError> {
        Ok(Self {
            quaternion: r.read_array()?,
            gyroscope: r.read_array()?,
            accelerometer: r.read_array()?,
            rpy: r.read_array()?,
            temperature: r.read()?,
        })
    }
}

/// `unitree_go/msg/MotorState`: one motor's measured state.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct MotorState {
    /// The motor's mode.
    pub mode: u8,
    /// Position \[rad\].
    pub q: f32,
    /// Velocity [rad/s].
    pub dq: f32,
    /// Acceleration [rad/s²].
    pub ddq: f32,
    /// Estimated torque [N m].
    pub tau_est: f32,
    /// Raw position.
    pub q_raw: f32,
    /// Raw velocity.
    pub dq_raw: f32,
    /// Raw acceleration.
    pub ddq_raw: f32,
    /// Temperature; `uint8` as in the SDK (see the module documentation).
    pub temperature: u8,
    /// Lost-frame count.
    pub lost: u32,
    /// Reserved.
    pub reserve: [u32; 2],
}

impl Message for MotorState {
    const TYPE: &'static str = "unitree_go/msg/MotorState";
    const DEFINITION: &'static str = "uint8 mode\nfloat32 q\nfloat32 dq\nfloat32 ddq\n\
                                      float32 tau_est\nfloat32 q_raw\nfloat32 dq_raw\n\
                                      float32 ddq_raw\nuint8 temperature\nuint32 lost\n\
                                      uint32[2] reserve\n";
    const FIELD_TYPES: &'static [Definition] = &[];

    fn write(&self, w: &mut CdrWriter) {
        w.write(self.mode);
        w.write_array(&[
            self.q,
            self.dq,
            self.ddq,
            self.tau_est,
            self.q_raw,
            self.dq_raw,
            self.ddq_raw,
        ]);
        w.write(self.temperature);
        w.write(self.lost);
        w.write_array(&self.reserve);
    }

    fn read(r: &mut CdrReader<'_>) -> Result<Self, CdrError> {
        let mode = r.read()?;
        let [q, dq, ddq, tau_est, q_raw, dq_raw, ddq_raw] = r.read_array()?;
        Ok(Self {
            mode,
            q,
            dq,
            ddq,
            tau_est,
            q_raw,
            dq_raw,
            ddq_raw,
            temperature: r.read()?,
            lost: r.read()?,
            reserve: r.read_array()?,
        })
    }
}

/// `unitree_go/msg/BmsState`: the battery management system's report.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct BmsState {
    /// Firmware version, major.
    pub version_high: u8,
    /// Firmware version, minor.
    pub version_low: u8,
    /// Status.
    pub status: u8,
    /// State of charge \[%\].
    pub soc: u8,
    /// Current.
    pub current: i32,
    /// Charge cycles.
    pub cycle: u16,
    /// Temperatures; `uint8` as in the SDK (see the module documentation).
    pub bq_ntc: [u8; 2],
    /// Temperatures; `uint8` as in the SDK (see the module documentation).
    pub mcu_ntc: [u8; 2],
    /// Cell voltages.
    pub cell_vol: [u16; 15],
}

impl Message for BmsState {
    const TYPE: &'static str = "unitree_go/msg/BmsState";
    const DEFINITION: &'static str = "uint8 version_high\nuint8 version_low\nuint8 status\n\
                                      uint8 soc\nint32 current\nuint16 cycle\nuint8[2] bq_ntc\n\
                                      uint8[2] mcu_ntc\nuint16[15] cell_vol\n";
    const FIELD_TYPES: &'static [Definition] = &[];

    fn write(&self, w: &mut CdrWriter) {
        w.write_array(&[self.version_high, self.version_low, self.status, self.soc]);
        w.write(self.current);
        w.write(self.cycle);
        w.write_array(&self.bq_ntc);
        w.write_array(&self.mcu_ntc);
        w.write_array(&self.cell_vol);
    }

    fn read(r: &mut CdrReader<'_>) -> Result<Self, CdrError> {
        let [version_high, version_low, status, soc] = r.read_array()?;
        Ok(Self {
            version_high,
            version_low,
            status,
            soc,
            current: r.read()?,
            cycle: r.read()?,
            bq_ntc: r.read_array()?,
            mcu_ntc: r.read_array()?,
            cell_vol: r.read_array()?,
        })
    }
}

/// `unitree_go/msg/LowState`, DDS topic `rt/lowstate`: the robot's motors, IMU, battery, foot
/// forces and remote, as it reports them. Signed like [`LowCmd`] ([`LowState::crc_ok`]), though
/// Unitree's simulator bridge leaves it unsigned.
#[derive(Debug, Clone, PartialEq)]
pub struct LowState {
    /// Frame header.
    pub head: [u8; 2],
    /// Control level.
    pub level_flag: u8,
    /// Reserved.
    pub frame_reserve: u8,
    /// Serial number.
    pub sn: [u32; 2],
    /// Version.
    pub version: [u32; 2],
    /// Bandwidth.
    pub bandwidth: u16,
    /// The trunk IMU.
    pub imu_state: ImuState,
    /// One state per motor slot, in the SDK's motor order ([`crate::go2::tandem_joint`]).
    pub motor_state: [MotorState; 20],
    /// The battery.
    pub bms_state: BmsState,
    /// Foot force sensors; the sources do not document their leg order.
    pub foot_force: [i16; 4],
    /// Estimated foot forces.
    pub foot_force_est: [i16; 4],
    /// Tick counter.
    pub tick: u32,
    /// The remote's raw bytes ([`crate::go2::RemoteButtons`], [`crate::go2::RemoteSticks`]).
    pub wireless_remote: [u8; 40],
    /// Bit flags.
    pub bit_flag: u8,
    /// Reel ADC reading.
    pub adc_reel: f32,
    /// Temperature; `uint8` as in the SDK (see the module documentation).
    pub temperature_ntc1: u8,
    /// Temperature; `uint8` as in the SDK (see the module documentation).
    pub temperature_ntc2: u8,
    /// Power supply voltage.
    pub power_v: f32,
    /// Power supply current.
    pub power_a: f32,
    /// Fan frequencies.
    pub fan_frequency: [u16; 4],
    /// Reserved.
    pub reserve: u32,
    /// The CRC of the rest of the state, [`LowState::compute_crc`].
    pub crc: u32,
}

impl Default for LowState {
    fn default() -> Self {
        Self {
            head: [0; 2],
            level_flag: 0,
            frame_reserve: 0,
            sn: [0; 2],
            version: [0; 2],
            bandwidth: 0,
            imu_state: ImuState::default(),
            motor_state: [MotorState::default(); 20],
            bms_state: BmsState::default(),
            foot_force: [0; 4],
            foot_force_est: [0; 4],
            tick: 0,
            wireless_remote: [0; 40],
            bit_flag: 0,
            adc_reel: 0.0,
            temperature_ntc1: 0,
            temperature_ntc2: 0,
            power_v: 0.0,
            power_a: 0.0,
            fan_frequency: [0; 4],
            reserve: 0,
            crc: 0,
        }
    }
}

impl Message for LowState {
    const TYPE: &'static str = "unitree_go/msg/LowState";
    const DEFINITION: &'static str = "uint8[2] head\nuint8 level_flag\nuint8 frame_reserve\n\
                                      uint32[2] sn\nuint32[2] version\nuint16 bandwidth\n\
                                      IMUState imu_state\nMotorState[20] motor_state\n\
                                      BmsState bms_state\nint16[4] foot_force\n\
                                      int16[4] foot_force_est\nuint32 tick\n\
                                      uint8[40] wireless_remote\nuint8 bit_flag\n\
                                      float32 adc_reel\nuint8 temperature_ntc1\n\
                                      uint8 temperature_ntc2\nfloat32 power_v\nfloat32 power_a\n\
                                      uint16[4] fan_frequency\nuint32 reserve\nuint32 crc\n";
    const FIELD_TYPES: &'static [Definition] = &[
        Definition::of::<ImuState>(),
        Definition::of::<MotorState>(),
        Definition::of::<BmsState>(),
    ];

    fn write(&self, w: &mut CdrWriter) {
        w.write_array(&self.head);
        w.write(self.level_flag);
        w.write(self.frame_reserve);
        w.write_array(&self.sn);
        w.write_array(&self.version);
        w.write(self.bandwidth);
        self.imu_state.write(w);
        write_each(&self.motor_state, w);
        self.bms_state.write(w);
        w.write_array(&self.foot_force);
        w.write_array(&self.foot_force_est);
        w.write(self.tick);
        w.write_array(&self.wireless_remote);
        w.write(self.bit_flag);
        w.write(self.adc_reel);
        w.write(self.temperature_ntc1);
        w.write(self.temperature_ntc2);
        w.write(self.power_v);
        w.write(self.power_a);
        w.write_array(&self.fan_frequency);
        w.write(self.reserve);
        w.write(self.crc);
    }

    fn read(r: &mut CdrReader<'_>) -> Result<Self, CdrError> {
        Ok(Self {
            head: r.read_array()?,
            level_flag: r.read()?,
            frame_reserve: r.read()?,
            sn: r.read_array()?,
            version: r.read_array()?,
            bandwidth: r.read()?,
            imu_state: ImuState::read(r)?,
            motor_state: read_each(r)?,
            bms_state: BmsState::read(r)?,
            foot_force: r.read_array()?,
            foot_force_est: r.read_array()?,
            tick: r.read()?,
            wireless_remote: r.read_array()?,
            bit_flag: r.read()?,
            adc_reel: r.read()?,
            temperature_ntc1: r.read()?,
            temperature_ntc2: r.read()?,
            power_v: r.read()?,
            power_a: r.read()?,
            fan_frequency: r.read_array()?,
            reserve: r.read()?,
            crc: r.read()?,
        })
    }
}

/// `unitree_go/msg/WirelessController`, DDS topic `rt/wirelesscontroller`: the remote's sticks
/// and keys, as the robot publishes them apart from [`LowState::wireless_remote`].
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct WirelessController {
    /// Left stick, x, in \[−1, 1\].
    pub lx: f32,
    /// Left stick, y, in \[−1, 1\].
    pub ly: f32,
    /// Right stick, x, in \[−1, 1\].
    pub rx: f32,
    /// Right stick, y, in \[−1, 1\].
    pub ry: f32,
    /// The keys as a bit field. Its layout is taken to be that of the raw remote's bytes 2 and 3
    /// (byte 2 the low byte), which no source states: an assumption, see
    /// [`WirelessController::buttons`].
    pub keys: u16,
}

impl Message for WirelessController {
    const TYPE: &'static str = "unitree_go/msg/WirelessController";
    const DEFINITION: &'static str =
        "float32 lx\nfloat32 ly\nfloat32 rx\nfloat32 ry\nuint16 keys\n";
    const FIELD_TYPES: &'static [Definition] = &[];

    fn write(&self, w: &mut CdrWriter) {
        w.write_array(&[self.lx, self.ly, self.rx, self.ry]);
        w.write(self.keys);
    }

    fn read(r: &mut CdrReader<'_>) -> Result<Self, CdrError> {
        let [lx, ly, rx, ry] = r.read_array()?;
        Ok(Self { lx, ly, rx, ry, keys: r.read()? })
    }
}

/// `unitree_go/msg/TimeSpec`: a time stamp.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct TimeSpec {
    /// Whole seconds.
    pub sec: i32,
    /// Nanoseconds added to `sec`.
    pub nanosec: u32,
}

impl Message for TimeSpec {
    const TYPE: &'static str = "unitree_go/msg/TimeSpec";
    const DEFINITION: &'static str = "int32 sec\nuint32 nanosec\n";
    const FIELD_TYPES: &'static [Definition] = &[];

    fn write(&self, w: &mut CdrWriter) {
        w.write(self.sec);
        w.write(self.nanosec);
    }

    fn read(r: &mut CdrReader<'_>) -> Result<Self, CdrError> {
        Ok(Self { sec: r.read()?, nanosec: r.read()? })
    }
}

/// `unitree_go/msg/PathPoint`: one point of the sport controller's planned path.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct PathPoint {
    /// Time from the path's start \[s\].
    pub t_from_start: f32,
    /// Position x \[m\].
    pub x: f32,
    /// Position y \[m\].
    pub y: f32,
    /// Heading \[rad\].
    pub yaw: f32,
    /// Velocity x [m/s].
    pub vx: f32,
    /// Velocity y [m/s].
    pub vy: f32,
    /// Yaw rate [rad/s].
    pub vyaw: f32,
}

impl Message for PathPoint {
    const TYPE: &'static str = "unitree_go/msg/PathPoint";
    const DEFINITION: &'static str = "float32 t_from_start\nfloat32 x\nfloat32 y\nfloat32 yaw\n\
                                      float32 vx\nfloat32 vy\nfloat32 vyaw\n";
    const FIELD_TYPES: &'static [Definition] = &[];

    fn write(&self, w: &mut CdrWriter) {
        w.write_array(&[self.t_from_start, self.x, self.y, self.yaw, self.vx, self.vy, self.vyaw]);
    }

    fn read(r: &mut CdrReader<'_>) -> Result<Self, CdrError> {
        let [t_from_start, x, y, yaw, vx, vy, vyaw] = r.read_array()?;
        Ok(Self { t_from_start, x, y, yaw, vx, vy, vyaw })
    }
}

/// `unitree_go/msg/SportModeState`, DDS topic `rt/sportmodestate`: the sport controller's
/// estimate of the body and feet. Ends with `path_point` as in the SDK; Unitree's ROS 2 `.msg`
/// file stops before it, and a message from a publisher built from that file fails to decode
/// here as truncated.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct SportModeState {
    /// When estimated.
    pub stamp: TimeSpec,
    /// Error code.
    pub error_code: u32,
    /// The trunk IMU.
    pub imu_state: ImuState,
    /// The sport mode: 0 idle, 1 balance stand, 2 pose, 3 locomotion, 5 lie down, 6 joint lock,
    /// 7 damping, 8 recovery stand, 10 sit, 11 front flip, 12 front jump, 13 front pounce.
    pub mode: u8,
    /// Progress of the current action.
    pub progress: f32,
    /// The gait: 0 idle, 1 trot, 2 run, 3 climb stair, 4 forward down stair, 9 adjust.
    pub gait_type: u8,
    /// Foot raise height \[m\].
    pub foot_raise_height: f32,
    /// Estimated body position \[m\].
    pub position: [f32; 3],
    /// Body height \[m\].
    pub body_height: f32,
    /// Estimated body velocity [m/s].
    pub velocity: [f32; 3],
    /// Yaw rate [rad/s].
    pub yaw_speed: f32,
    /// Obstacle ranges \[m\].
    pub range_obstacle: [f32; 4],
    /// Foot forces.
    pub foot_force: [i16; 4],
    /// Foot positions in the body frame \[m\], x, y, z per foot.
    pub foot_position_body: [f32; 12],
    /// Foot velocities in the body frame [m/s], x, y, z per foot.
    pub foot_speed_body: [f32; 12],
    /// The planned path.
    pub path_point: [PathPoint; 10],
}

impl Message for SportModeState {
    const TYPE: &'static str = "unitree_go/msg/SportModeState";
    const DEFINITION: &'static str = "TimeSpec stamp\nuint32 error_code\nIMUState imu_state\n\
                                      uint8 mode\nfloat32 progress\nuint8 gait_type\n\
                                      float32 foot_raise_height\nfloat32[3] position\n\
                                      float32 body_height\nfloat32[3] velocity\n\
                                      float32 yaw_speed\nfloat32[4] range_obstacle\n\
                                      int16[4] foot_force\nfloat32[12] foot_position_body\n\
                                      float32[12] foot_speed_body\nPathPoint[10] path_point\n";
    const FIELD_TYPES: &'static [Definition] = &[
        Definition::of::<TimeSpec>(),
        Definition::of::<ImuState>(),
        Definition::of::<PathPoint>(),
    ];

    fn write(&self, w: &mut CdrWriter) {
        self.stamp.write(w);
        w.write(self.error_code);
        self.imu_state.write(w);
        w.write(self.mode);
        w.write(self.progress);
        w.write(self.gait_type);
        w.write(self.foot_raise_height);
        w.write_array(&self.position);
        w.write(self.body_height);
        w.write_array(&self.velocity);
        w.write(self.yaw_speed);
        w.write_array(&self.range_obstacle);
        w.write_array(&self.foot_force);
        w.write_array(&self.foot_position_body);
        w.write_array(&self.foot_speed_body);
        write_each(&self.path_point, w);
    }

    fn read(r: &mut CdrReader<'_>) -> Result<Self, CdrError> {
        Ok(Self {
            stamp: TimeSpec::read(r)?,
            error_code: r.read()?,
            imu_state: ImuState::read(r)?,
            mode: r.read()?,
            progress: r.read()?,
            gait_type: r.read()?,
            foot_raise_height: r.read()?,
            position: r.read_array()?,
            body_height: r.read()?,
            velocity: r.read_array()?,
            yaw_speed: r.read()?,
            range_obstacle: r.read_array()?,
            foot_force: r.read_array()?,
            foot_position_body: r.read_array()?,
            foot_speed_body: r.read_array()?,
            path_point: read_each(r)?,
        })
    }
}
