//! The Go2's wire contract against the facts of the Go2 SDK: the CDR payload offsets of
//! `LowCmd_` and `LowState_`, their C-struct images (the CRC's input), the CRC vectors that the
//! SDK's own CRC reproduces, the motor order and the remote's raw bytes.
//!
//! The layouts are checked twice: field by field at the offsets the SDK's layout gives, and as a
//! whole against the same values laid out here by the rules alone (CDR's natural alignment from
//! the payload's start; the Python SDK's `struct` format strings for the C images).

use proptest::prelude::*;
use tandem_shared::cdr::CdrReader;
use tandem_shared::go2::{
    self, HEAD, LEG_MOTORS, LEVEL_LOW, LOW_CMD_C_SIZE, LOW_STATE_C_SIZE, MODE_SERVO, MOTOR_SLOTS,
    POS_STOP_F, RemoteButtons, RemoteSticks, VEL_STOP_F, crc32_words, from_sdk_order, sdk_slot,
    tandem_joint, to_sdk_order,
};
use tandem_shared::msg::unitree_api::{
    Request, RequestHeader, RequestIdentity, RequestLease, RequestPolicy, Response, ResponseHeader,
    ResponseStatus,
};
use tandem_shared::msg::unitree_go::{
    BmsCmd, BmsState, ImuState, LowCmd, LowState, MotorCmd, MotorState, PathPoint, SportModeState,
    TimeSpec, WirelessController,
};
use tandem_shared::msg::{Message, dds_type_name};
use tandem_shared::robot::JOINT_NAMES;

/// The CDR encapsulation header before every payload.
const HEADER: usize = 4;

/// The SDK's CRC rule exactly as its C code states it, bit by bit: the reference for the
/// crate's table-driven [`crc32_words`].
fn crc32_bitwise(words: &[u32]) -> u32 {
    const POLY: u32 = 0x04C1_1DB7;
    let mut crc = 0xFFFF_FFFFu32;
    for &word in words {
        for bit in (0..32).rev() {
            crc = if crc & 0x8000_0000 != 0 { (crc << 1) ^ POLY } else { crc << 1 };
            if word & (1 << bit) != 0 {
                crc ^= POLY;
            }
        }
    }
    crc
}

/// The little-endian words of a C image, the crc word included.
fn words(image: &[u8]) -> Vec<u32> {
    image.chunks_exact(4).map(|w| u32::from_le_bytes(w.try_into().unwrap())).collect()
}

/// Little-endian bytes of a field, to compare with an encoding.
trait Le {
    fn bytes(&self) -> Vec<u8>;
}

macro_rules! le {
    ($($ty:ty),*) => {$(
        impl Le for $ty {
            fn bytes(&self) -> Vec<u8> {
                self.to_le_bytes().to_vec()
            }
        }
    )*};
}
le!(u8, i16, u16, i32, u32, i64, f32);

impl<T: Le, const N: usize> Le for [T; N] {
    fn bytes(&self) -> Vec<u8> {
        self.iter().flat_map(Le::bytes).collect()
    }
}

/// Asserts that each field's bytes are at its offset, counted from `base` in `bytes`.
fn check_offsets(bytes: &[u8], base: usize, fields: &[(usize, Vec<u8>)]) {
    for (offset, expected) in fields {
        let at = base + offset;
        assert_eq!(&bytes[at..at + expected.len()], &expected[..], "field at offset {offset}");
    }
}

/// Hands out distinct values and records each one's bytes in the order handed out, which is
/// field order when a struct literal is written in field order (Rust evaluates its fields in
/// the order written).
#[derive(Default)]
struct Distinct {
    next: u32,
    scalars: Vec<Vec<u8>>,
}

impl Distinct {
    fn bump(&mut self) -> u32 {
        self.next += 1;
        self.next
    }
    fn record<T: Le>(&mut self, value: T) -> T {
        self.scalars.push(value.bytes());
        value
    }
    fn u8(&mut self) -> u8 {
        let n = self.bump();
        self.record(n as u8)
    }
    fn u16(&mut self) -> u16 {
        let n = self.bump();
        self.record(0xA000 | n as u16)
    }
    fn i16(&mut self) -> i16 {
        let n = self.bump();
        self.record(-(n as i16))
    }
    fn u32(&mut self) -> u32 {
        let n = self.bump();
        self.record(0xC0DE_0000 | n)
    }
    fn i32(&mut self) -> i32 {
        let n = self.bump();
        self.record(-1000 * n as i32)
    }
    fn f32(&mut self) -> f32 {
        let n = self.bump();
        self.record(n as f32 + 0.25)
    }
    fn array<T, const N: usize>(&mut self, mut each: impl FnMut(&mut Self) -> T) -> [T; N] {
        std::array::from_fn(|_| each(self))
    }
}

fn distinct_motor_cmd(v: &mut Distinct) -> MotorCmd {
    MotorCmd {
        mode: v.u8(),
        q: v.f32(),
        dq: v.f32(),
        tau: v.f32(),
        kp: v.f32(),
        kd: v.f32(),
        reserve: v.array(Distinct::u32),
    }
}

/// A command with a distinct value in every field, and those values' bytes in field order.
fn distinct_low_cmd() -> (LowCmd, Vec<Vec<u8>>) {
    let mut v = Distinct::default();
    let cmd = LowCmd {
        head: v.array(Distinct::u8),
        level_flag: v.u8(),
        frame_reserve: v.u8(),
        sn: v.array(Distinct::u32),
        version: v.array(Distinct::u32),
        bandwidth: v.u16(),
        motor_cmd: v.array(distinct_motor_cmd),
        bms_cmd: BmsCmd { off: v.u8(), reserve: v.array(Distinct::u8) },
        wireless_remote: v.array(Distinct::u8),
        led: v.array(Distinct::u8),
        fan: v.array(Distinct::u8),
        gpio: v.u8(),
        reserve: v.u32(),
        crc: v.u32(),
    };
    (cmd, v.scalars)
}

fn distinct_imu_state(v: &mut Distinct) -> ImuState {
    ImuState {
        quaternion: v.array(Distinct::f32),
        gyroscope: v.array(Distinct::f32),
        accelerometer: v.array(Distinct::f32),
        rpy: v.array(Distinct::f32),
        temperature: v.u8(),
    }
}

fn distinct_motor_state(v: &mut Distinct) -> MotorState {
    MotorState {
        mode: v.u8(),
        q: v.f32(),
        dq: v.f32(),
        ddq: v.f32(),
        tau_est: v.f32(),
        q_raw: v.f32(),
        dq_raw: v.f32(),
        ddq_raw: v.f32(),
        temperature: v.u8(),
        lost: v.u32(),
        reserve: v.array(Distinct::u32),
    }
}

/// A state with a distinct value in every field, and those values' bytes in field order.
fn distinct_low_state() -> (LowState, Vec<Vec<u8>>) {
    let mut v = Distinct::default();
    let state = LowState {
        head: v.array(Distinct::u8),
        level_flag: v.u8(),
        frame_reserve: v.u8(),
        sn: v.array(Distinct::u32),
        version: v.array(Distinct::u32),
        bandwidth: v.u16(),
        imu_state: distinct_imu_state(&mut v),
        motor_state: v.array(distinct_motor_state),
        bms_state: BmsState {
            version_high: v.u8(),
            version_low: v.u8(),
            status: v.u8(),
            soc: v.u8(),
            current: v.i32(),
            cycle: v.u16(),
            bq_ntc: v.array(Distinct::u8),
            mcu_ntc: v.array(Distinct::u8),
            cell_vol: v.array(Distinct::u16),
        },
        foot_force: v.array(Distinct::i16),
        foot_force_est: v.array(Distinct::i16),
        tick: v.u32(),
        wireless_remote: v.array(Distinct::u8),
        bit_flag: v.u8(),
        adc_reel: v.f32(),
        temperature_ntc1: v.u8(),
        temperature_ntc2: v.u8(),
        power_v: v.f32(),
        power_a: v.f32(),
        fan_frequency: v.array(Distinct::u16),
        reserve: v.u32(),
        crc: v.u32(),
    };
    (state, v.scalars)
}

/// The CDR payload of `scalars` by the rule alone: each aligned to its size from the payload's
/// start, structs adding nothing.
fn cdr_payload(scalars: &[Vec<u8>]) -> Vec<u8> {
    let mut out = Vec::new();
    for scalar in scalars {
        out.resize(out.len().next_multiple_of(scalar.len()), 0);
        out.extend_from_slice(scalar);
    }
    out
}

/// `scalars` packed by a Python `struct` format in `<` mode (standard sizes, no implicit
/// padding), as the Python SDK builds the C image it signs: `x` is a zero byte.
fn pack(format: &str, scalars: &[Vec<u8>]) -> Vec<u8> {
    let mut out = Vec::new();
    let mut values = scalars.iter();
    let mut count = String::new();
    for code in format.strip_prefix('<').unwrap().chars() {
        if code.is_ascii_digit() {
            count.push(code);
            continue;
        }
        let repeat = if count.is_empty() { 1 } else { count.parse().unwrap() };
        count.clear();
        for _ in 0..repeat {
            let size = match code {
                'x' => {
                    out.push(0);
                    continue;
                }
                'B' | 'b' => 1,
                'H' | 'h' => 2,
                'I' | 'i' | 'f' => 4,
                _ => panic!("format code {code}"),
            };
            let value = values.next().expect("a value for every format code");
            assert_eq!(value.len(), size, "format code {code} at byte {}", out.len());
            out.extend_from_slice(value);
        }
    }
    assert!(values.next().is_none(), "a format code for every value");
    out
}

/// The Python SDK's `struct` format of the C `LowCmd_`.
fn low_cmd_format() -> String {
    format!("<4B4IH2x{}4B55Bx2I", "B3x5f3I".repeat(20))
}

/// The Python SDK's `struct` format of the C `LowState_`.
fn low_state_format() -> String {
    format!("<4B4IH2x13fb3x{}4BiH4b15H8hI41B3xf2b2x2f4h2I", "B3x7fb3x3I".repeat(20))
}

/// Encodes to `len` bytes that decode back to `message` with nothing left over.
fn encode_round_trip<M: Message + PartialEq + std::fmt::Debug>(message: &M, len: usize) -> Vec<u8> {
    let bytes = message.to_cdr();
    assert_eq!(bytes.len(), len, "{}", M::TYPE);
    assert_eq!(bytes[..HEADER], [0x00, 0x01, 0x00, 0x00], "XCDR1 little-endian");
    let mut reader = CdrReader::new(&bytes).unwrap();
    assert_eq!(M::read(&mut reader).as_ref(), Ok(message), "{}", M::TYPE);
    assert_eq!(reader.remaining(), 0, "{}", M::TYPE);
    bytes
}

#[test]
fn low_cmd_fields_are_at_the_sdk_wire_offsets() {
    let (cmd, scalars) = distinct_low_cmd();
    let bytes = encode_round_trip(&cmd, 812);
    let mut fields = vec![
        (0, cmd.head.bytes()),
        (2, cmd.level_flag.bytes()),
        (3, cmd.frame_reserve.bytes()),
        (4, cmd.sn.bytes()),
        (12, cmd.version.bytes()),
        (20, cmd.bandwidth.bytes()),
    ];
    for (i, m) in cmd.motor_cmd.iter().enumerate() {
        // Element 0's mode directly follows bandwidth; every later one is 4-aligned.
        let mode = if i == 0 { 22 } else { 56 + 36 * (i - 1) };
        fields.push((mode, m.mode.bytes()));
        fields.push((24 + 36 * i, [m.q, m.dq, m.tau, m.kp, m.kd].bytes()));
        fields.push((44 + 36 * i, m.reserve.bytes()));
    }
    fields.extend([
        (740, cmd.bms_cmd.off.bytes()),
        (741, cmd.bms_cmd.reserve.bytes()),
        (744, cmd.wireless_remote.bytes()),
        (784, cmd.led.bytes()),
        (796, cmd.fan.bytes()),
        (798, cmd.gpio.bytes()),
        (800, cmd.reserve.bytes()),
        (804, cmd.crc.bytes()),
    ]);
    check_offsets(&bytes, HEADER, &fields);
    assert_eq!(bytes[HEADER + 23], 0, "the one pad byte of motor_cmd[0]");
    assert_eq!(bytes[HEADER..], cdr_payload(&scalars));
}

#[test]
fn low_state_fields_are_at_the_sdk_wire_offsets() {
    let (state, scalars) = distinct_low_state();
    let bytes = encode_round_trip(&state, 1180);
    let imu = &state.imu_state;
    let bms = &state.bms_state;
    let mut fields = vec![
        (0, state.head.bytes()),
        (2, state.level_flag.bytes()),
        (3, state.frame_reserve.bytes()),
        (4, state.sn.bytes()),
        (12, state.version.bytes()),
        (20, state.bandwidth.bytes()),
        (24, imu.quaternion.bytes()),
        (40, imu.gyroscope.bytes()),
        (52, imu.accelerometer.bytes()),
        (64, imu.rpy.bytes()),
        (76, imu.temperature.bytes()),
    ];
    for (i, m) in state.motor_state.iter().enumerate() {
        let mode = if i == 0 { 77 } else { 124 + 48 * (i - 1) };
        let base = 48 * i;
        fields.extend([
            (mode, m.mode.bytes()),
            (base + 80, m.q.bytes()),
            (base + 84, m.dq.bytes()),
            (base + 88, m.ddq.bytes()),
            (base + 92, m.tau_est.bytes()),
            (base + 96, m.q_raw.bytes()),
            (base + 100, m.dq_raw.bytes()),
            (base + 104, m.ddq_raw.bytes()),
            (base + 108, m.temperature.bytes()),
            (base + 112, m.lost.bytes()),
            (base + 116, m.reserve.bytes()),
        ]);
    }
    fields.extend([
        (1036, [bms.version_high, bms.version_low, bms.status, bms.soc].bytes()),
        (1040, bms.current.bytes()),
        (1044, bms.cycle.bytes()),
        (1046, bms.bq_ntc.bytes()),
        (1048, bms.mcu_ntc.bytes()),
        (1050, bms.cell_vol.bytes()),
        (1080, state.foot_force.bytes()),
        (1088, state.foot_force_est.bytes()),
        (1096, state.tick.bytes()),
        (1100, state.wireless_remote.bytes()),
        (1140, state.bit_flag.bytes()),
        (1144, state.adc_reel.bytes()),
        (1148, state.temperature_ntc1.bytes()),
        (1149, state.temperature_ntc2.bytes()),
        (1152, state.power_v.bytes()),
        (1156, state.power_a.bytes()),
        (1160, state.fan_frequency.bytes()),
        (1168, state.reserve.bytes()),
        (1172, state.crc.bytes()),
    ]);
    check_offsets(&bytes, HEADER, &fields);
    assert_eq!(bytes[HEADER..], cdr_payload(&scalars));
}

#[test]
fn low_cmd_c_image_is_the_sdk_struct() {
    let (cmd, scalars) = distinct_low_cmd();
    let image = cmd.c_image();
    assert_eq!(image.len(), 812);
    assert_eq!(LOW_CMD_C_SIZE, 812);
    let mut fields = vec![
        (0, cmd.head.bytes()),
        (2, cmd.level_flag.bytes()),
        (3, cmd.frame_reserve.bytes()),
        (4, cmd.sn.bytes()),
        (12, cmd.version.bytes()),
        (20, cmd.bandwidth.bytes()),
        (22, vec![0, 0]),
    ];
    for (i, m) in cmd.motor_cmd.iter().enumerate() {
        let base = 24 + 36 * i;
        fields.extend([
            (base, vec![m.mode, 0, 0, 0]),
            (base + 4, [m.q, m.dq, m.tau, m.kp, m.kd].bytes()),
            (base + 24, m.reserve.bytes()),
        ]);
    }
    fields.extend([
        (744, [cmd.bms_cmd.off].bytes()),
        (745, cmd.bms_cmd.reserve.bytes()),
        (748, cmd.wireless_remote.bytes()),
        (788, cmd.led.bytes()),
        (800, cmd.fan.bytes()),
        (802, cmd.gpio.bytes()),
        (803, vec![0]),
        (804, cmd.reserve.bytes()),
        (808, cmd.crc.bytes()),
    ]);
    check_offsets(&image, 0, &fields);
    assert_eq!(image[..], pack(&low_cmd_format(), &scalars));
}

#[test]
fn low_state_c_image_is_the_sdk_struct() {
    let (state, scalars) = distinct_low_state();
    let image = state.c_image();
    assert_eq!(image.len(), 1180);
    assert_eq!(LOW_STATE_C_SIZE, 1180);
    assert_eq!(image[..], pack(&low_state_format(), &scalars));
    check_offsets(
        &image,
        0,
        &[
            (24, state.imu_state.quaternion.bytes()),
            (80, state.motor_state[0].mode.bytes()),
            (84, state.motor_state[0].q.bytes()),
            (128, state.motor_state[1].mode.bytes()),
            (1040, state.bms_state.version_high.bytes()),
            (1044, state.bms_state.current.bytes()),
            (1104, state.wireless_remote.bytes()),
            (1176, state.crc.bytes()),
        ],
    );
}

#[test]
fn crc_vectors_of_the_sdk() {
    assert_eq!(LowCmd::default().compute_crc(), 0x4B5A_4880, "all-zero LowCmd");
    assert_eq!(LowCmd::new().compute_crc(), 0x06E5_77CD, "SDK-initialised LowCmd");

    let damping = LowCmd::damping(8.0);
    assert_eq!(damping.crc, 0x0D4E_C9D4, "legs kd 8, slots 12-19 at the stop values");
    assert!(damping.crc_ok());
    let mut unused_zeroed = damping.clone();
    unused_zeroed.motor_cmd[LEG_MOTORS..].fill(MotorCmd::default());
    assert_eq!(unused_zeroed.compute_crc(), 0x382B_DFEB, "legs kd 8, slots 12-19 zeroed");
    assert_eq!(LowCmd::damping(0.0).crc, 0x90D4_C714, "legs all zero, slots 12-19 at the stop");

    assert_eq!(LowState::default().compute_crc(), 0x85F1_1EA6, "all-zero LowState");

    assert_eq!(POS_STOP_F.to_bits(), 0x4EFF_D2B9);
    assert_eq!(f64::from(POS_STOP_F), 2.146e9, "2.146e9 is exact in f32");
    assert_eq!(VEL_STOP_F.to_bits(), 0x467A_0000);

    // The bitwise rule agrees on every vector, over 202 and 294 words.
    for (cmd, crc) in [(LowCmd::default(), 0x4B5A_4880), (LowCmd::new(), 0x06E5_77CD)] {
        let image = cmd.c_image();
        assert_eq!(crc32_bitwise(&words(&image)[..202]), crc);
    }
    assert_eq!(crc32_bitwise(&[0; 294]), 0x85F1_1EA6);
}

#[test]
fn the_crc_field_does_not_enter_the_crc() {
    let (mut cmd, _) = distinct_low_cmd();
    let crc = cmd.compute_crc();
    for value in [0, 1, crc, u32::MAX] {
        cmd.crc = value;
        assert_eq!(cmd.compute_crc(), crc);
    }
    cmd.sign();
    assert_eq!(cmd.crc, crc);
    assert!(cmd.crc_ok());
    cmd.motor_cmd[4].kd += 1.0;
    assert!(!cmd.crc_ok());

    let (mut state, _) = distinct_low_state();
    let crc = state.compute_crc();
    state.crc = !crc;
    assert_eq!(state.compute_crc(), crc);
    assert!(!state.crc_ok());
    state.sign();
    assert!(state.crc_ok());
    assert_eq!(crc32_words(words(&state.c_image())[..294].iter().copied()), crc);
}

proptest! {
    #[test]
    fn the_table_crc_is_the_bitwise_rule(words in prop::collection::vec(any::<u32>(), 0..400)) {
        prop_assert_eq!(crc32_words(words.iter().copied()), crc32_bitwise(&words));
    }

    #[test]
    fn any_flipped_bit_of_a_command_image_changes_its_crc(bit in 0..202 * 32usize) {
        let cmd = LowCmd::damping(8.0);
        let mut image = cmd.c_image();
        image[bit / 8] ^= 1 << (bit % 8);
        prop_assert_ne!(crc32_words(words(&image)[..202].iter().copied()), cmd.crc);
    }

    #[test]
    fn any_flipped_bit_of_a_state_image_changes_its_crc(bit in 0..294 * 32usize) {
        let (mut state, _) = distinct_low_state();
        state.sign();
        let mut image = state.c_image();
        image[bit / 8] ^= 1 << (bit % 8);
        prop_assert_ne!(crc32_words(words(&image)[..294].iter().copied()), state.crc);
    }

    /// A bit flipped on the wire that changes a field, any but the CRC, fails the check.
    #[test]
    fn a_command_corrupted_on_the_wire_fails_its_crc(bit in 0..804 * 8usize) {
        let (mut cmd, _) = distinct_low_cmd();
        cmd.sign();
        let mut bytes = cmd.to_cdr();
        bytes[HEADER + bit / 8] ^= 1 << (bit % 8);
        let received = LowCmd::from_cdr(&bytes).unwrap();
        // A flip in CDR padding changes no field.
        prop_assert_eq!(received.crc_ok(), received == cmd);
    }
}

#[test]
fn new_is_the_sdk_initialised_command_and_damping_the_safe_one() {
    let stop = MotorCmd { mode: 1, q: 2.146e9, dq: 16000.0, ..MotorCmd::default() };
    assert_eq!(MotorCmd::STOP, stop);
    let new = LowCmd::new();
    let expected =
        LowCmd { head: [0xFE, 0xEF], level_flag: 0xFF, motor_cmd: [stop; 20], ..LowCmd::default() };
    assert_eq!(new, expected);
    assert_eq!((HEAD, LEVEL_LOW, MOTOR_SLOTS), ([0xFE, 0xEF], 0xFF, 20));

    let damping = LowCmd::damping(5.0);
    for (slot, motor) in damping.motor_cmd.iter().enumerate() {
        let expected = if slot < 12 {
            MotorCmd { mode: MODE_SERVO, kd: 5.0, ..MotorCmd::default() }
        } else {
            stop
        };
        assert_eq!(*motor, expected, "slot {slot}");
    }
    assert_eq!(LowCmd { motor_cmd: new.motor_cmd, crc: 0, ..damping.clone() }, new);
    assert!(damping.crc_ok());
}

#[test]
fn the_motor_order_maps_tandem_joints_to_sdk_slots_and_back() {
    // FL hip, FR calf, RL thigh, RR hip.
    for (joint, slot) in [(0, 3), (5, 2), (7, 10), (9, 6)] {
        assert_eq!(sdk_slot(joint), slot);
        assert_eq!(tandem_joint(slot), joint);
    }
    for joint in 0..12 {
        assert_eq!(tandem_joint(sdk_slot(joint)), joint);
    }

    // The SDK's motor names by slot: legs FR, FL, RR, RL, joints 0 hip, 1 thigh, 2 calf.
    let sdk_names: Vec<String> = ["FR", "FL", "RR", "RL"]
        .iter()
        .flat_map(|leg| (0..3).map(move |joint| format!("{leg}_{joint}")))
        .collect();
    let as_sdk_name = |name: &str| {
        let (leg, rest) = name.split_once('_').unwrap();
        let joint = ["hip", "thigh", "calf"].iter().position(|j| rest.starts_with(j)).unwrap();
        format!("{leg}_{joint}")
    };
    for (joint, name) in JOINT_NAMES.iter().enumerate() {
        assert_eq!(sdk_names[sdk_slot(joint)], as_sdk_name(name), "{name}");
    }
    let in_sdk_order = to_sdk_order(&JOINT_NAMES).map(as_sdk_name);
    assert_eq!(in_sdk_order.to_vec(), sdk_names);

    let values: [i32; 12] = std::array::from_fn(|i| 10 * i as i32);
    assert_eq!(from_sdk_order(&to_sdk_order(&values)), values);
    assert_eq!(to_sdk_order(&from_sdk_order(&values)), values);
}

#[test]
fn remote_buttons_are_bytes_2_and_3() {
    // The SDK's layout: (name, button, byte, bit).
    let layout = [
        ("R1", RemoteButtons::R1, 2, 0),
        ("L1", RemoteButtons::L1, 2, 1),
        ("START", RemoteButtons::START, 2, 2),
        ("SELECT", RemoteButtons::SELECT, 2, 3),
        ("R2", RemoteButtons::R2, 2, 4),
        ("L2", RemoteButtons::L2, 2, 5),
        ("F1", RemoteButtons::F1, 2, 6),
        ("F3", RemoteButtons::F3, 2, 7),
        ("A", RemoteButtons::A, 3, 0),
        ("B", RemoteButtons::B, 3, 1),
        ("X", RemoteButtons::X, 3, 2),
        ("Y", RemoteButtons::Y, 3, 3),
        ("UP", RemoteButtons::UP, 3, 4),
        ("RIGHT", RemoteButtons::RIGHT, 3, 5),
        ("DOWN", RemoteButtons::DOWN, 3, 6),
        ("LEFT", RemoteButtons::LEFT, 3, 7),
    ];
    assert_eq!(RemoteButtons::named("Z"), None);
    assert_eq!(RemoteButtons::named("F2"), None);
    for (name, button, byte, bit) in layout {
        let mut raw = [0; 40];
        raw[byte] = 1 << bit;
        assert_eq!(RemoteButtons::from_wireless_remote(&raw), button, "byte {byte} bit {bit}");
        assert_eq!(RemoteButtons::named(name), Some(button));
        assert_eq!(RemoteButtons::named(&name.to_lowercase()), Some(button));
        assert!(!go2::is_silent(&raw));
    }

    let mut raw = [0; 40];
    raw[2] = 0b0010_0001; // R1, L2
    raw[3] = 0b1000_0010; // B, Left
    let held = RemoteButtons::from_wireless_remote(&raw);
    assert_eq!(
        held,
        RemoteButtons::R1 | RemoteButtons::L2 | RemoteButtons::B | RemoteButtons::LEFT
    );
    assert!(held.contains(RemoteButtons::L2 | RemoteButtons::B));
    assert!(held.contains(RemoteButtons::default()));
    assert!(!held.contains(RemoteButtons::A));
    assert!(!held.contains(RemoteButtons::L2 | RemoteButtons::A));

    let keys = WirelessController { keys: 0x8021, ..WirelessController::default() };
    assert_eq!(keys.buttons(), RemoteButtons::R1 | RemoteButtons::L2 | RemoteButtons::LEFT);
}

#[test]
fn remote_sticks_are_little_endian_floats() {
    let mut raw = [0; 40];
    for (at, value) in [(4, 0.5f32), (8, -0.25), (12, 1.0), (16, 0.75), (20, -1.0)] {
        raw[at..at + 4].copy_from_slice(&value.to_le_bytes());
    }
    assert_eq!(
        RemoteSticks::from_wireless_remote(&raw),
        RemoteSticks { lx: 0.5, ly: -1.0, rx: -0.25, ry: 1.0 }
    );
    assert!(go2::is_silent(&[0; 40]));
    assert!(!go2::is_silent(&raw));
    assert_eq!(RemoteSticks::from_wireless_remote(&[0; 40]), RemoteSticks::default());
}

#[test]
fn a_request_with_json_round_trips() {
    let request = Request {
        header: RequestHeader {
            identity: RequestIdentity {
                id: 0x0102_0304_0506_0708,
                api_id: go2::MOTION_SWITCHER_SELECT_MODE,
            },
            lease: RequestLease { id: 0 },
            policy: RequestPolicy { priority: -2, noreply: true },
        },
        parameter: r#"{"name": "normal"}"#.into(),
        binary: vec![],
    };
    let bytes = encode_round_trip(&request, HEADER + 60);
    #[rustfmt::skip]
    check_offsets(&bytes, HEADER, &[
        (0, 0x0102_0304_0506_0708i64.bytes()), // identity.id
        (8, 1002i64.bytes()),                  // identity.api_id
        (16, 0i64.bytes()),                    // lease.id
        (24, (-2i32).bytes()),                 // policy.priority
        (28, vec![1, 0, 0, 0]),                // noreply, then padding to 32
        (32, 19u32.bytes()),                   // parameter length, NUL included
        (36, b"{\"name\": \"normal\"}\0".to_vec()), // 36..55
        (55, vec![0]),                         // padding to 56
        (56, 0u32.bytes()),                    // binary count, ends at 60
    ]);
    let with_binary = Request { binary: vec![1, 2, 3], ..request };
    encode_round_trip(&with_binary, HEADER + 63);

    let response = Response {
        header: ResponseHeader {
            identity: with_binary.header.identity,
            status: ResponseStatus { code: 3203 },
        },
        data: r#"{"form": "0", "name": ""}"#.into(),
        binary: vec![9],
    };
    let bytes = response.to_cdr();
    assert_eq!(Response::from_cdr(&bytes), Ok(response));
    assert_eq!(bytes[HEADER + 16..HEADER + 20], 3203i32.to_le_bytes());
}

#[test]
fn sport_mode_state_and_wireless_controller_round_trip() {
    let mut v = Distinct::default();
    let state = SportModeState {
        stamp: TimeSpec { sec: v.i32(), nanosec: v.u32() },
        error_code: v.u32(),
        imu_state: distinct_imu_state(&mut v),
        mode: v.u8(),
        progress: v.f32(),
        gait_type: v.u8(),
        foot_raise_height: v.f32(),
        position: v.array(Distinct::f32),
        body_height: v.f32(),
        velocity: v.array(Distinct::f32),
        yaw_speed: v.f32(),
        range_obstacle: v.array(Distinct::f32),
        foot_force: v.array(Distinct::i16),
        foot_position_body: v.array(Distinct::f32),
        foot_speed_body: v.array(Distinct::f32),
        path_point: v.array(|v| PathPoint {
            t_from_start: v.f32(),
            x: v.f32(),
            y: v.f32(),
            yaw: v.f32(),
            vx: v.f32(),
            vy: v.f32(),
            vyaw: v.f32(),
        }),
    };
    let payload = cdr_payload(&v.scalars);
    assert_eq!(payload.len(), 512);
    let bytes = encode_round_trip(&state, HEADER + 512);
    assert_eq!(bytes[HEADER..], payload);
    check_offsets(
        &bytes,
        HEADER,
        &[
            (64, state.imu_state.temperature.bytes()),
            (65, state.mode.bytes()),
            (68, state.progress.bytes()),
            (72, state.gait_type.bytes()),
            (232, state.path_point[0].t_from_start.bytes()),
        ],
    );
    encode_round_trip(&SportModeState::default(), HEADER + 512);

    let controller = WirelessController { lx: -0.5, ly: 0.25, rx: 1.0, ry: -1.0, keys: 0x0102 };
    let bytes = encode_round_trip(&controller, HEADER + 18);
    assert_eq!(bytes[HEADER + 16..], [0x02, 0x01]);
}

#[test]
fn definitions_and_names_follow_the_sdk() {
    assert_eq!(dds_type_name(LowCmd::TYPE), "unitree_go::msg::dds_::LowCmd_");
    assert_eq!(
        dds_type_name("sensor_msgs/msg/PointCloud2"),
        "sensor_msgs::msg::dds_::PointCloud2_"
    );
    assert_eq!(dds_type_name(ImuState::TYPE), "unitree_go::msg::dds_::IMUState_");
    assert_eq!(dds_type_name(Request::TYPE), "unitree_api::msg::dds_::Request_");

    assert_eq!(go2::request_topic(go2::MOTION_SWITCHER_SERVICE), "rt/api/motion_switcher/request");
    assert_eq!(go2::response_topic(go2::SPORT_SERVICE), "rt/api/sport/response");
    assert_eq!(
        [go2::LOWCMD_TOPIC, go2::LOWSTATE_TOPIC, go2::SPORT_MODE_STATE_TOPIC],
        ["rt/lowcmd", "rt/lowstate", "rt/sportmodestate"]
    );

    assert_eq!(
        [
            go2::MOTION_SWITCHER_CHECK_MODE,
            go2::MOTION_SWITCHER_SELECT_MODE,
            go2::MOTION_SWITCHER_RELEASE_MODE
        ],
        [1001, 1002, 1003]
    );
    assert_eq!(
        [
            go2::SPORT_DAMP,
            go2::SPORT_BALANCE_STAND,
            go2::SPORT_STOP_MOVE,
            go2::SPORT_STAND_UP,
            go2::SPORT_STAND_DOWN,
            go2::SPORT_RECOVERY_STAND,
            go2::SPORT_MOVE
        ],
        [1001, 1002, 1003, 1004, 1005, 1006, 1008]
    );

    let schema = LowState::schema();
    for nested in ["IMUState", "MotorState", "BmsState"] {
        assert!(schema.contains(&format!("\nMSG: unitree_go/{nested}\n")), "{nested}");
    }
    assert!(LowCmd::schema().contains("\nMSG: unitree_go/MotorCmd\n"));
    assert!(LowCmd::DEFINITION.starts_with("uint8[2] head\nuint8 level_flag\n"));
    assert!(LowCmd::DEFINITION.contains("\nMotorCmd[20] motor_cmd\n"));
    // uint8 as in the SDK, never the int8 of the ROS 2 .msg files.
    for schema in [LowState::schema(), SportModeState::schema()] {
        assert!(schema.lines().all(|line| !line.starts_with("int8")), "{schema}");
    }
    assert!(schema.contains("uint8 temperature\n") && schema.contains("uint8[2] bq_ntc\n"));
    assert!(SportModeState::DEFINITION.ends_with("PathPoint[10] path_point\n"));
}
