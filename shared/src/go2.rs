//! The Unitree Go2's low-level wire contract: its DDS topics and services, the SDK's motor order,
//! the CRC that signs every [`LowCmd`], the commands the SDK starts from, and the remote's raw
//! bytes. The message types themselves are in [`crate::msg::unitree_go`] and
//! [`crate::msg::unitree_api`].
//!
//! The robot speaks DDS directly: topic `rt/<name>` carries ROS 2 type `pkg/msg/Type` under the
//! DDS type name [`crate::msg::dds_type_name`] gives, in the XCDR1 encoding [`crate::cdr`]
//! writes. This module is the only place where the SDK's motor order (legs FR, FL, RR, RL)
//! exists: the hardware adapter and its simulated twin convert at their boundary with
//! [`to_sdk_order`] and [`from_sdk_order`], and everything else keeps tandem's order
//! ([`crate::robot`]).

use std::ops::BitOr;

use crate::msg::unitree_go::{
    BmsCmd, BmsState, ImuState, LowCmd, LowState, MotorCmd, MotorState, WirelessController,
};
use crate::robot::JOINT_COUNT;

/// Motor slots in [`LowCmd::motor_cmd`] and [`LowState::motor_state`].
pub const MOTOR_SLOTS: usize = 20;
/// The slots the Go2's legs use, 0–11; the SDK leaves the others at [`MotorCmd::STOP`].
pub const LEG_MOTORS: usize = 12;
const _: () = assert!(LEG_MOTORS == JOINT_COUNT && LEG_MOTORS <= MOTOR_SLOTS);

/// [`MotorCmd::q`] meaning "no position target" (the SDK's `PosStopF`); exact as an `f32`, bits
/// `0x4EFFD2B9`.
pub const POS_STOP_F: f32 = 2.146e9;
/// [`MotorCmd::dq`] meaning "no velocity target" (the SDK's `VelStopF`), bits `0x467A0000`.
pub const VEL_STOP_F: f32 = 16000.0;
/// [`MotorCmd::mode`]: the motor runs in servo (FOC) mode and follows the command.
pub const MODE_SERVO: u8 = 0x01;
/// [`MotorCmd::mode`]: the motor is passive (stopped).
pub const MODE_PASSIVE: u8 = 0x00;
/// [`LowCmd::level_flag`] for low-level control (the SDK's `LOWLEVEL`).
pub const LEVEL_LOW: u8 = 0xFF;
/// [`LowCmd::head`] of every command.
pub const HEAD: [u8; 2] = [0xFE, 0xEF];

/// Motor commands to the robot, [`LowCmd`], at up to 500 Hz (the SDK's examples send every
/// 2 ms).
pub const LOWCMD_TOPIC: &str = "rt/lowcmd";
/// The robot's motors, IMU, battery and remote, [`LowState`].
pub const LOWSTATE_TOPIC: &str = "rt/lowstate";
/// The remote's sticks and keys, [`WirelessController`].
pub const WIRELESS_CONTROLLER_TOPIC: &str = "rt/wirelesscontroller";
/// The sport controller's estimate of body and feet,
/// [`crate::msg::unitree_go::SportModeState`].
pub const SPORT_MODE_STATE_TOPIC: &str = "rt/sportmodestate";
/// The L1 LiDAR's cloud, a [`crate::msg::sensor_msgs::PointCloud2`] in frame `utlidar_lidar`.
pub const LIDAR_CLOUD_TOPIC: &str = "rt/utlidar/cloud";

/// The service that drives the robot in its own sport mode; API ids `SPORT_*`.
pub const SPORT_SERVICE: &str = "sport";
/// The service that releases and selects the robot's own controller; API ids
/// `MOTION_SWITCHER_*`. Release the mode before streaming [`LowCmd`]s: while the sport
/// controller runs, it drives the motors itself.
pub const MOTION_SWITCHER_SERVICE: &str = "motion_switcher";

/// The topic a [`crate::msg::unitree_api::Request`] to `service` is published on:
/// `rt/api/<service>/request`.
pub fn request_topic(service: &str) -> String {
    format!("rt/api/{service}/request")
}

/// The topic `service` publishes its [`crate::msg::unitree_api::Response`]s on:
/// `rt/api/<service>/response`.
pub fn response_topic(service: &str) -> String {
    format!("rt/api/{service}/response")
}

/// [`MOTION_SWITCHER_SERVICE`] CheckMode: parameter `{}`, data `{"form": …, "name": <mode>}`, an
/// empty name meaning released. To take low-level control: [`MOTION_SWITCHER_RELEASE_MODE`], then
/// poll this until the name is empty.
pub const MOTION_SWITCHER_CHECK_MODE: i64 = 1001;
/// [`MOTION_SWITCHER_SERVICE`] SelectMode: parameter `{"name": <mode>}`; `"normal"` gives control
/// back to the sport controller.
pub const MOTION_SWITCHER_SELECT_MODE: i64 = 1002;
/// [`MOTION_SWITCHER_SERVICE`] ReleaseMode: parameter `{}`, releases the active mode.
pub const MOTION_SWITCHER_RELEASE_MODE: i64 = 1003;

// The sport service's API ids; firmware generations have renumbered some.
/// [`SPORT_SERVICE`] Damp: every joint damped, the sport controller's soft collapse.
pub const SPORT_DAMP: i64 = 1001;
/// [`SPORT_SERVICE`] BalanceStand: stand and balance.
pub const SPORT_BALANCE_STAND: i64 = 1002;
/// [`SPORT_SERVICE`] StopMove: stop walking.
pub const SPORT_STOP_MOVE: i64 = 1003;
/// [`SPORT_SERVICE`] StandUp.
pub const SPORT_STAND_UP: i64 = 1004;
/// [`SPORT_SERVICE`] StandDown: lie down.
pub const SPORT_STAND_DOWN: i64 = 1005;
/// [`SPORT_SERVICE`] RecoveryStand: get up from lying or fallen.
pub const SPORT_RECOVERY_STAND: i64 = 1006;
/// [`SPORT_SERVICE`] Move: walk at a velocity.
pub const SPORT_MOVE: i64 = 1008;

/// Tandem joint index → SDK motor slot. Tandem orders the legs FL, FR, RL, RR and the SDK FR,
/// FL, RR, RL, both with hip, thigh, calf within a leg: the two differ by swapping the legs of
/// the front pair and of the rear pair, so the permutation is its own inverse and this one table
/// also maps slots to joints.
const LEG_SWAP: [usize; JOINT_COUNT] = [3, 4, 5, 0, 1, 2, 9, 10, 11, 6, 7, 8];
const _: () = {
    let mut i = 0;
    while i < JOINT_COUNT {
        assert!(LEG_SWAP[LEG_SWAP[i]] == i);
        i += 1;
    }
};

/// The SDK motor slot of tandem joint `joint` ([`crate::robot::JOINT_NAMES`] order).
///
/// # Panics
///
/// If `joint` is not below 12.
pub const fn sdk_slot(joint: usize) -> usize {
    LEG_SWAP[joint]
}

/// The tandem joint driven by SDK motor slot `slot`, the inverse of [`sdk_slot`].
///
/// # Panics
///
/// If `slot` is not a leg slot (below [`LEG_MOTORS`]).
pub const fn tandem_joint(slot: usize) -> usize {
    LEG_SWAP[slot]
}

/// Per-joint values in tandem's order rearranged into the SDK's slot order.
pub fn to_sdk_order<T: Copy>(joints: &[T; JOINT_COUNT]) -> [T; JOINT_COUNT] {
    std::array::from_fn(|slot| joints[tandem_joint(slot)])
}

/// Per-slot values in the SDK's order rearranged into tandem's joint order.
pub fn from_sdk_order<T: Copy>(slots: &[T; JOINT_COUNT]) -> [T; JOINT_COUNT] {
    std::array::from_fn(|joint| slots[sdk_slot(joint)])
}

/// The CRC polynomial of the Go2 SDK.
const CRC_POLY: u32 = 0x04C1_1DB7;

/// The CRC of every byte value, most significant bit first.
const CRC_TABLE: [u32; 256] = {
    let mut table = [0; 256];
    let mut byte = 0;
    while byte < 256 {
        let mut crc = (byte as u32) << 24;
        let mut bit = 0;
        while bit < 8 {
            crc = if crc & 0x8000_0000 != 0 { (crc << 1) ^ CRC_POLY } else { crc << 1 };
            bit += 1;
        }
        table[byte] = crc;
        byte += 1;
    }
    table
};

/// The Go2 SDK's CRC-32 of a sequence of 32-bit words: polynomial `0x04C11DB7`, initial value
/// `0xFFFFFFFF`, no reflection, no final XOR, each word taken from bit 31 down to bit 0 by the
/// SDK's rule: shift `crc` left by one, XOR the polynomial if the bit shifted out was set, then
/// XOR it again if the word's bit is set.
///
/// That rule is CRC-32/MPEG-2 of the words written big-endian, computed here a byte at a time
/// from a table.
pub fn crc32_words(words: impl IntoIterator<Item = u32>) -> u32 {
    words.into_iter().fold(0xFFFF_FFFF, |crc, word| {
        word.to_be_bytes()
            .into_iter()
            .fold(crc, |crc, byte| (crc << 8) ^ CRC_TABLE[usize::from((crc >> 24) as u8 ^ byte)])
    })
}

/// Size of the Go2 SDK's `LowCmd_` as a C struct, [`LowCmd::c_image`].
pub const LOW_CMD_C_SIZE: usize = 812;
/// Size of the Go2 SDK's `LowState_` as a C struct, [`LowState::c_image`].
pub const LOW_STATE_C_SIZE: usize = 1180;

/// The CRC of a C image: over its little-endian words but the last, which is the `crc` field.
fn image_crc(image: &[u8]) -> u32 {
    let (words, _) = image[..image.len() - 4].as_chunks::<4>();
    crc32_words(words.iter().map(|word| u32::from_le_bytes(*word)))
}

/// A scalar member of a C struct: aligned to its size, as on the Go2's x86-64 and aarch64
/// computers.
trait CScalar: Copy {
    const SIZE: usize;
    fn put_le(self, out: &mut [u8]);
}

macro_rules! c_scalar {
    ($($ty:ty),*) => {$(
        impl CScalar for $ty {
            const SIZE: usize = size_of::<$ty>();
            fn put_le(self, out: &mut [u8]) {
                out.copy_from_slice(&self.to_le_bytes());
            }
        }
    )*};
}
c_scalar!(u8, i16, u16, i32, u32, f32);

/// A message as the Go2 SDK's C struct, the layout the CRC is computed over.
trait CStruct {
    /// The struct's alignment: its largest member's.
    const ALIGN: usize;
    /// Lays out the members in order.
    fn members(&self, c: &mut CImage<'_>);
}

/// A C struct image being laid out: each scalar at the next multiple of its size, each struct at
/// the next multiple of its alignment and padded to one at its end. Padding is left zero, as the
/// SDK zeroes a command before filling it, so that the CRC is reproducible.
struct CImage<'a> {
    bytes: &'a mut [u8],
    len: usize,
}

impl CImage<'_> {
    /// The image of `value`, which must fill exactly `N` bytes.
    fn of<S: CStruct, const N: usize>(value: &S) -> [u8; N] {
        let mut bytes = [0; N];
        let mut image = CImage { bytes: &mut bytes, len: 0 };
        image.put_struct(value);
        debug_assert_eq!(image.len, N, "the C layout fills the image");
        bytes
    }

    fn align(&mut self, alignment: usize) {
        self.len = self.len.next_multiple_of(alignment);
    }

    fn put<T: CScalar>(&mut self, value: T) {
        self.align(T::SIZE);
        value.put_le(&mut self.bytes[self.len..self.len + T::SIZE]);
        self.len += T::SIZE;
    }

    fn put_all<T: CScalar>(&mut self, values: &[T]) {
        for &value in values {
            self.put(value);
        }
    }

    fn put_struct<S: CStruct>(&mut self, value: &S) {
        self.align(S::ALIGN);
        value.members(self);
        self.align(S::ALIGN);
    }

    fn put_structs<S: CStruct>(&mut self, values: &[S]) {
        for value in values {
            self.put_struct(value);
        }
    }
}

impl CStruct for MotorCmd {
    const ALIGN: usize = 4;
    fn members(&self, c: &mut CImage<'_>) {
        c.put(self.mode);
        c.put_all(&[self.q, self.dq, self.tau, self.kp, self.kd]);
        c.put_all(&self.reserve);
    }
}

impl CStruct for BmsCmd {
    const ALIGN: usize = 1;
    fn members(&self, c: &mut CImage<'_>) {
        c.put(self.off);
        c.put_all(&self.reserve);
    }
}

impl CStruct for LowCmd {
    const ALIGN: usize = 4;
    fn members(&self, c: &mut CImage<'_>) {
        c.put_all(&self.head);
        c.put(self.level_flag);
        c.put(self.frame_reserve);
        c.put_all(&self.sn);
        c.put_all(&self.version);
        c.put(self.bandwidth);
        c.put_structs(&self.motor_cmd);
        c.put_struct(&self.bms_cmd);
        c.put_all(&self.wireless_remote);
        c.put_all(&self.led);
        c.put_all(&self.fan);
        c.put(self.gpio);
        c.put(self.reserve);
        c.put(self.crc);
    }
}

impl CStruct for ImuState {
    const ALIGN: usize = 4;
    fn members(&self, c: &mut CImage<'_>) {
        c.put_all(&self.quaternion);
        c.put_all(&self.gyroscope);
        c.put_all(&self.accelerometer);
        c.put_all(&self.rpy);
        c.put(self.temperature);
    }
}

impl CStruct for MotorState {
    const ALIGN: usize = 4;
    fn members(&self, c: &mut CImage<'_>) {
        c.put(self.mode);
        c.put_all(&[
            self.q,
            self.dq,
            self.ddq,
            self.tau_est,
            self.q_raw,
            self.dq_raw,
            self.ddq_raw,
        ]);
        c.put(self.temperature);
        c.put(self.lost);
        c.put_all(&self.reserve);
    }
}

impl CStruct for BmsState {
    const ALIGN: usize = 4;
    fn members(&self, c: &mut CImage<'_>) {
        c.put_all(&[self.version_high, self.version_low, self.status, self.soc]);
        c.put(self.current);
        c.put(self.cycle);
        c.put_all(&self.bq_ntc);
        c.put_all(&self.mcu_ntc);
        c.put_all(&self.cell_vol);
    }
}

impl CStruct for LowState {
    const ALIGN: usize = 4;
    fn members(&self, c: &mut CImage<'_>) {
        c.put_all(&self.head);
        c.put(self.level_flag);
        c.put(self.frame_reserve);
        c.put_all(&self.sn);
        c.put_all(&self.version);
        c.put(self.bandwidth);
        c.put_struct(&self.imu_state);
        c.put_structs(&self.motor_state);
        c.put_struct(&self.bms_state);
        c.put_all(&self.foot_force);
        c.put_all(&self.foot_force_est);
        c.put(self.tick);
        c.put_all(&self.wireless_remote);
        c.put(self.bit_flag);
        c.put(self.adc_reel);
        c.put(self.temperature_ntc1);
        c.put(self.temperature_ntc2);
        c.put(self.power_v);
        c.put(self.power_a);
        c.put_all(&self.fan_frequency);
        c.put(self.reserve);
        c.put(self.crc);
    }
}

impl MotorCmd {
    /// What the SDK fills every slot with: servo mode, no position or velocity target
    /// ([`POS_STOP_F`], [`VEL_STOP_F`]) and zero gains and torque, so the motor exerts nothing.
    pub const STOP: Self = Self {
        mode: MODE_SERVO,
        q: POS_STOP_F,
        dq: VEL_STOP_F,
        tau: 0.0,
        kp: 0.0,
        kd: 0.0,
        reserve: [0; 3],
    };
}

impl LowCmd {
    /// The command the Go2 SDK starts from: [`HEAD`], [`LEVEL_LOW`], every slot at
    /// [`MotorCmd::STOP`], everything else zero. Unlike [`LowCmd::default`] (all zeros, as a
    /// received message starts) it is a valid command; it is unsigned, for the caller fills in
    /// the legs and then calls [`LowCmd::sign`].
    pub fn new() -> Self {
        Self {
            head: HEAD,
            level_flag: LEVEL_LOW,
            motor_cmd: [MotorCmd::STOP; MOTOR_SLOTS],
            ..Self::default()
        }
    }

    /// The safe fallback command, signed: every leg motor in servo mode with zero targets, gains
    /// and torque except the velocity gain `kd` [N m s/rad], so that the legs resist motion and
    /// the robot sinks softly (8 is the value Unitree's RL deployment uses); the unused slots
    /// stay at [`MotorCmd::STOP`].
    pub fn damping(kd: f32) -> Self {
        let mut command = Self::new();
        for motor in &mut command.motor_cmd[..LEG_MOTORS] {
            *motor = MotorCmd { mode: MODE_SERVO, kd, ..MotorCmd::default() };
        }
        command.sign();
        command
    }

    /// The command as the Go2 SDK's C struct `LowCmd_` (natural alignment, padding zeroed): the
    /// bytes its CRC covers. Not what goes on the wire, which is CDR ([`crate::msg::Message`]).
    pub fn c_image(&self) -> [u8; LOW_CMD_C_SIZE] {
        CImage::of(self)
    }

    /// The CRC of the command: [`crc32_words`] over the first 202 little-endian words of
    /// [`LowCmd::c_image`], everything but [`LowCmd::crc`] itself.
    pub fn compute_crc(&self) -> u32 {
        image_crc(&self.c_image())
    }

    /// Stores [`LowCmd::compute_crc`] in [`LowCmd::crc`]; the robot drops an unsigned command.
    /// Sign after the last change and before encoding.
    pub fn sign(&mut self) {
        self.crc = self.compute_crc();
    }

    /// True if [`LowCmd::crc`] is the command's CRC.
    pub fn crc_ok(&self) -> bool {
        self.crc == self.compute_crc()
    }
}

impl LowState {
    /// The state as the Go2 SDK's C struct `LowState_` (natural alignment, padding zeroed): the
    /// bytes its CRC covers.
    pub fn c_image(&self) -> [u8; LOW_STATE_C_SIZE] {
        CImage::of(self)
    }

    /// The CRC of the state: [`crc32_words`] over the first 294 little-endian words of
    /// [`LowState::c_image`], everything but [`LowState::crc`] itself.
    pub fn compute_crc(&self) -> u32 {
        image_crc(&self.c_image())
    }

    /// Stores [`LowState::compute_crc`] in [`LowState::crc`], as the robot does; for a simulator
    /// that stands in for it (Unitree's own simulator bridge does not sign).
    pub fn sign(&mut self) {
        self.crc = self.compute_crc();
    }

    /// True if [`LowState::crc`] is the state's CRC.
    pub fn crc_ok(&self) -> bool {
        self.crc == self.compute_crc()
    }
}

/// The remote's buttons: bit `i` of byte 2 of the raw `wireless_remote` bytes is bit `i`, bit `i`
/// of byte 3 is bit `8 + i`, the layout of the Go2 SDK's joystick data.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Hash)]
pub struct RemoteButtons(pub u16);

impl RemoteButtons {
    /// R1.
    pub const R1: Self = Self(1 << 0);
    /// L1.
    pub const L1: Self = Self(1 << 1);
    /// Start.
    pub const START: Self = Self(1 << 2);
    /// Select.
    pub const SELECT: Self = Self(1 << 3);
    /// R2.
    pub const R2: Self = Self(1 << 4);
    /// L2.
    pub const L2: Self = Self(1 << 5);
    /// F1.
    pub const F1: Self = Self(1 << 6);
    /// F3.
    pub const F3: Self = Self(1 << 7);
    /// A.
    pub const A: Self = Self(1 << 8);
    /// B.
    pub const B: Self = Self(1 << 9);
    /// X.
    pub const X: Self = Self(1 << 10);
    /// Y.
    pub const Y: Self = Self(1 << 11);
    /// Up on the direction pad.
    pub const UP: Self = Self(1 << 12);
    /// Right on the direction pad.
    pub const RIGHT: Self = Self(1 << 13);
    /// Down on the direction pad.
    pub const DOWN: Self = Self(1 << 14);
    /// Left on the direction pad.
    pub const LEFT: Self = Self(1 << 15);

    /// Each button by its name, as the constants spell it.
    const NAMES: [(&'static str, Self); 16] = [
        ("R1", Self::R1),
        ("L1", Self::L1),
        ("START", Self::START),
        ("SELECT", Self::SELECT),
        ("R2", Self::R2),
        ("L2", Self::L2),
        ("F1", Self::F1),
        ("F3", Self::F3),
        ("A", Self::A),
        ("B", Self::B),
        ("X", Self::X),
        ("Y", Self::Y),
        ("UP", Self::UP),
        ("RIGHT", Self::RIGHT),
        ("DOWN", Self::DOWN),
        ("LEFT", Self::LEFT),
    ];

    /// The button called `name` as its constant is (`"L2"`, `"START"`, …), in any case; `None`
    /// for any other name. For buttons named in configuration files.
    pub fn named(name: &str) -> Option<Self> {
        Self::NAMES.iter().find(|(known, _)| known.eq_ignore_ascii_case(name)).map(|&(_, b)| b)
    }

    /// The buttons held in [`LowState::wireless_remote`].
    pub const fn from_wireless_remote(raw: &[u8; 40]) -> Self {
        Self(u16::from_le_bytes([raw[2], raw[3]]))
    }

    /// True if every button of `buttons` is held (true for none).
    pub const fn contains(self, buttons: Self) -> bool {
        self.0 & buttons.0 == buttons.0
    }
}

impl BitOr for RemoteButtons {
    type Output = Self;

    fn bitor(self, other: Self) -> Self {
        Self(self.0 | other.0)
    }
}

/// The remote's sticks, each axis in \[−1, 1\].
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct RemoteSticks {
    /// Left stick, x.
    pub lx: f32,
    /// Left stick, y.
    pub ly: f32,
    /// Right stick, x.
    pub rx: f32,
    /// Right stick, y.
    pub ry: f32,
}

impl RemoteSticks {
    /// The sticks in [`LowState::wireless_remote`]: little-endian `f32`s at bytes 4 (lx),
    /// 8 (rx), 12 (ry) and 20 (ly).
    pub const fn from_wireless_remote(raw: &[u8; 40]) -> Self {
        const fn f32_at(raw: &[u8; 40], at: usize) -> f32 {
            f32::from_le_bytes([raw[at], raw[at + 1], raw[at + 2], raw[at + 3]])
        }
        Self { lx: f32_at(raw, 4), ly: f32_at(raw, 20), rx: f32_at(raw, 8), ry: f32_at(raw, 12) }
    }
}

/// True if the raw `wireless_remote` bytes are all zero, which is how the robot reports no
/// remote: the SDK's wrapper takes 3 s of silence for a lost remote.
pub fn is_silent(raw: &[u8; 40]) -> bool {
    raw.iter().all(|&byte| byte == 0)
}

impl WirelessController {
    /// [`WirelessController::keys`] as buttons. This assumes that `keys` has the raw remote's
    /// bit layout ([`RemoteButtons`]: byte 2 low, byte 3 high), which no Unitree source states.
    pub const fn buttons(&self) -> RemoteButtons {
        RemoteButtons(self.keys)
    }
}
