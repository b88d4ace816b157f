//! Tandem's DDS against genuine CycloneDDS 0.10.2, the robot's own DDS: a C peer built here
//! from `tests/cyclone/peer.c` and the C types `idlc` generates from
//! `tests/cyclone/unitree_go.idl` exchanges `rt/lowcmd` and `rt/lowstate` with tandem's RustDDS
//! writers and readers ([`tandem_shared::dds`]) on loopback.
//!
//! What the robot would see: a [`LowCmd`] tandem writes arrives in Cyclone's C struct as
//! exactly [`LowCmd::c_image`], so the robot computes the CRC tandem signed; the peer's
//! `LowState_` decodes in tandem to the very values it put in each field; and a [`LowState`]
//! tandem writes (as its twin of the Go2 does) arrives as exactly [`LowState::c_image`].
//!
//! Ignored by default, as they need CycloneDDS's C library, headers and IDL compiler, and gcc:
//! `cargo test -p tandem-tests --test cyclone_interop -- --ignored` (`.ci/run` installs them and
//! runs it). Each test has a domain of its own, which no other test uses.

use std::io::{BufRead, BufReader, Read};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::OnceLock;
use std::sync::mpsc::{Receiver, RecvTimeoutError, sync_channel};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};
use tandem_shared::dds::{DdsConfig, Participant};
use tandem_shared::go2::{
    LOW_CMD_C_SIZE, LOW_STATE_C_SIZE, LOWCMD_TOPIC, LOWSTATE_TOPIC, crc32_words,
};
use tandem_shared::msg::unitree_go::{
    BmsCmd, BmsState, ImuState, LowCmd, LowState, MotorCmd, MotorState,
};

/// How long a test waits for discovery and samples, and how long the peer runs.
const TIMEOUT: Duration = Duration::from_secs(20);
/// How many samples the peer prints before it exits.
const SAMPLES: usize = 3;
/// How often tandem writes while it waits for the peer.
const WRITE_PERIOD: Duration = Duration::from_millis(20);
/// The seed of the peer's `LowState_`, `PEER_SEED` in `peer.c`.
const PEER_SEED: u32 = 1;

/// The peer's CycloneDDS configuration: loopback only, as the SDK's simulator setups do.
const CYCLONE_ON_LO: &str = "<CycloneDDS><Domain><General><Interfaces><NetworkInterface name=\"lo\"/></Interfaces>\
     </General></Domain></CycloneDDS>";

/// The deterministic values `peer.c` puts in a `LowState_`: the k-th scalar in field order, k
/// counting up from the seed, as each type takes it.
struct Values {
    k: u32,
}

impl Values {
    fn next(&mut self) -> u32 {
        self.k += 1;
        self.k - 1
    }
    fn u8(&mut self) -> u8 {
        self.next() as u8
    }
    fn i16(&mut self) -> i16 {
        (-1000 - self.next() as i32) as i16
    }
    fn u16(&mut self) -> u16 {
        (1000 + self.next()) as u16
    }
    fn i32(&mut self) -> i32 {
        -100_000 - self.next() as i32
    }
    fn u32(&mut self) -> u32 {
        0xA500_0000 + self.next()
    }
    fn f32(&mut self) -> f32 {
        let n = self.next();
        (if n & 1 == 1 { -1.0 } else { 1.0 }) * (n as f32 + 0.25)
    }
    fn array<T, const N: usize>(&mut self, mut next: impl FnMut(&mut Self) -> T) -> [T; N] {
        std::array::from_fn(|_| next(self))
    }

    fn motor_cmd(&mut self) -> MotorCmd {
        MotorCmd {
            mode: self.u8(),
            q: self.f32(),
            dq: self.f32(),
            tau: self.f32(),
            kp: self.f32(),
            kd: self.f32(),
            reserve: self.array(Self::u32),
        }
    }

    /// A command with a distinct value in every field (by the same rule), unsigned.
    fn low_cmd(seed: u32) -> LowCmd {
        let mut v = Self { k: seed };
        // Struct expressions evaluate their fields in the order written: the wire order here.
        LowCmd {
            head: v.array(Self::u8),
            level_flag: v.u8(),
            frame_reserve: v.u8(),
            sn: v.array(Self::u32),
            version: v.array(Self::u32),
            bandwidth: v.u16(),
            motor_cmd: v.array(Self::motor_cmd),
            bms_cmd: BmsCmd { off: v.u8(), reserve: v.array(Self::u8) },
            wireless_remote: v.array(Self::u8),
            led: v.array(Self::u8),
            fan: v.array(Self::u8),
            gpio: v.u8(),
            reserve: v.u32(),
            crc: v.u32(),
        }
    }

    fn motor_state(&mut self) -> MotorState {
        MotorState {
            mode: self.u8(),
            q: self.f32(),
            dq: self.f32(),
            ddq: self.f32(),
            tau_est: self.f32(),
            q_raw: self.f32(),
            dq_raw: self.f32(),
            ddq_raw: self.f32(),
            temperature: self.u8(),
            lost: self.u32(),
            reserve: self.array(Self::u32),
        }
    }

    /// `fill_low_state` of `peer.c`.
    fn low_state(seed: u32) -> LowState {
        let mut v = Self { k: seed };
        LowState {
            head: v.array(Self::u8),
            level_flag: v.u8(),
            frame_reserve: v.u8(),
            sn: v.array(Self::u32),
            version: v.array(Self::u32),
            bandwidth: v.u16(),
            imu_state: ImuState {
                quaternion: v.array(Self::f32),
                gyroscope: v.array(Self::f32),
                accelerometer: v.array(Self::f32),
                rpy: v.array(Self::f32),
                temperature: v.u8(),
            },
            motor_state: v.array(Self::motor_state),
            bms_state: BmsState {
                version_high: v.u8(),
                version_low: v.u8(),
                status: v.u8(),
                soc: v.u8(),
                current: v.i32(),
                cycle: v.u16(),
                bq_ntc: v.array(Self::u8),
                mcu_ntc: v.array(Self::u8),
                cell_vol: v.array(Self::u16),
            },
            foot_force: v.array(Self::i16),
            foot_force_est: v.array(Self::i16),
            tick: v.u32(),
            wireless_remote: v.array(Self::u8),
            bit_flag: v.u8(),
            adc_reel: v.f32(),
            temperature_ntc1: v.u8(),
            temperature_ntc2: v.u8(),
            power_v: v.f32(),
            power_a: v.f32(),
            fan_frequency: v.array(Self::u16),
            reserve: v.u32(),
            crc: v.u32(),
        }
    }
}

/// Runs `command`, or fails naming what is missing.
fn run(mut command: Command, what: &str, missing: &str) {
    let program = command.get_program().to_string_lossy().into_owned();
    let output = command.output().unwrap_or_else(|e| {
        panic!("cannot run {program} ({e}): {missing}");
    });
    assert!(
        output.status.success(),
        "{what} failed ({}); {missing}\n{}{}",
        output.status,
        String::from_utf8_lossy(&output.stdout),
        String::from_utf8_lossy(&output.stderr)
    );
}

/// The peer's binary, built once per test run: `idlc` on the IDL, then gcc against its output
/// and libddsc.
fn peer_binary() -> &'static Path {
    static PEER: OnceLock<PathBuf> = OnceLock::new();
    PEER.get_or_init(|| {
        const INSTALL: &str = "install CycloneDDS 0.10.2: apt install cyclonedds-dev \
                               cyclonedds-tools (idlc, dds/dds.h, libddsc) and gcc";
        let sources = Path::new(env!("CARGO_MANIFEST_DIR")).join("cyclone");
        let dir = std::env::temp_dir().join(format!("tandem-cyclone-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap();
        let mut idlc = Command::new("idlc");
        idlc.arg("-o").arg(&dir).arg(sources.join("unitree_go.idl"));
        run(idlc, "idlc (CycloneDDS's IDL compiler, package cyclonedds-tools)", INSTALL);
        let binary = dir.join("peer");
        let mut gcc = Command::new("gcc");
        gcc.args(["-std=c11", "-O1", "-Wall", "-Wextra", "-Werror", "-I"])
            .arg(&dir)
            .arg(sources.join("peer.c"))
            .arg(dir.join("unitree_go.c"))
            .arg("-o")
            .arg(&binary)
            .arg("-lddsc");
        run(gcc, "gcc on peer.c (dds/dds.h and libddsc come with cyclonedds-dev)", INSTALL);
        binary
    })
}

/// The running peer: its stdout line by line, its stderr once it ends.
struct Peer {
    child: Child,
    lines: Receiver<String>,
    stderr: Option<JoinHandle<String>>,
    seen: Vec<String>,
}

impl Peer {
    /// Starts the peer on `domain`, printing the samples of `what` (`lowcmd` or `lowstate`).
    fn start(domain: u16, what: &str) -> Self {
        let mut child = Command::new(peer_binary())
            .args([domain.to_string(), TIMEOUT.as_secs().to_string(), SAMPLES.to_string()])
            .arg(what)
            .env("CYCLONEDDS_URI", CYCLONE_ON_LO)
            .stdin(Stdio::null())
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .expect("the peer starts");
        let stdout = child.stdout.take().unwrap();
        let mut stderr = child.stderr.take().unwrap();
        let (sender, lines) = sync_channel(64);
        std::thread::Builder::new()
            .name("peer-stdout".into())
            .spawn(move || {
                for line in BufReader::new(stdout).lines() {
                    let Ok(line) = line else { break };
                    if sender.send(line).is_err() {
                        break;
                    }
                }
            })
            .unwrap();
        let stderr = std::thread::Builder::new()
            .name("peer-stderr".into())
            .spawn(move || {
                let mut text = String::new();
                let _ = stderr.read_to_string(&mut text);
                text
            })
            .unwrap();
        let mut peer = Self { child, lines, stderr: Some(stderr), seen: Vec::new() };
        let started = peer.next_line(Duration::from_secs(10)).unwrap_or_default();
        let version = started.strip_prefix("started cyclonedds ").unwrap_or_else(|| {
            peer.fail(&format!("the peer did not start (first line {started:?})"))
        });
        assert!(version.starts_with("0.10."), "CycloneDDS 0.10.x wanted, the peer has {version}");
        eprintln!("peer: {started}");
        peer
    }

    /// The peer's next line, waiting at most `timeout`; status lines are kept for `fail`.
    fn next_line(&mut self, timeout: Duration) -> Option<String> {
        match self.lines.recv_timeout(timeout) {
            Ok(line) => {
                if !line.starts_with("low") {
                    self.seen.push(line.clone());
                }
                Some(line)
            }
            Err(RecvTimeoutError::Timeout | RecvTimeoutError::Disconnected) => None,
        }
    }

    /// Fails the test with `why`, the peer's status lines and its stderr.
    fn fail(&mut self, why: &str) -> ! {
        let _ = self.child.kill();
        let _ = self.child.wait();
        let stderr = self.stderr.take().and_then(|h| h.join().ok()).unwrap_or_default();
        panic!(
            "{why}\npeer's status lines: {:?}\npeer's stderr:\n{stderr}\n(Discovery on loopback \
             needs lo up; if it never matches, run inside `unshare -rn` after `ip link set lo \
             up; ip link set lo multicast on`.)",
            self.seen
        );
    }

    /// Waits for the peer to exit after its last sample, and checks it exited well.
    fn finish(mut self) {
        let deadline = Instant::now() + Duration::from_secs(5);
        while Instant::now() < deadline {
            if let Some(status) = self.child.try_wait().unwrap() {
                if status.success() {
                    return;
                }
                self.fail(&format!("the peer exited with {status}"));
            }
            std::thread::sleep(Duration::from_millis(10));
        }
        self.fail("the peer did not exit after its last sample");
    }
}

impl Drop for Peer {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

/// The bytes of a `KIND HEX` line, if it is one.
fn sample_bytes(line: &str, kind: &str) -> Option<Vec<u8>> {
    let hex = line.strip_prefix(kind)?.strip_prefix(' ')?;
    assert!(hex.len().is_multiple_of(2), "odd hex from the peer: {line}");
    Some(
        (0..hex.len())
            .step_by(2)
            .map(|i| u8::from_str_radix(&hex[i..i + 2], 16).unwrap())
            .collect(),
    )
}

/// The first byte where `got` and `want` differ, for the failure message.
fn first_difference(got: &[u8], want: &[u8]) -> String {
    match got.iter().zip(want).position(|(a, b)| a != b) {
        Some(at) => {
            format!("first difference at byte {at}: {:#04x}, not {:#04x}", got[at], want[at])
        }
        None => format!("{} bytes, not {}", got.len(), want.len()),
    }
}

/// Tandem's participant on `domain`, on loopback.
fn participant(domain: u16) -> Participant {
    Participant::new(&DdsConfig { domain, interface: Some("lo".into()) }).unwrap()
}

#[test]
#[ignore = "needs CycloneDDS 0.10.2: apt install cyclonedds-dev cyclonedds-tools (.ci/run does)"]
fn lowcmd_reaches_cyclone_as_the_image_its_crc_covers() {
    const DOMAIN: u16 = 41;
    let mut peer = Peer::start(DOMAIN, "lowcmd");
    let dds = participant(DOMAIN);
    let mut writer = dds.writer::<LowCmd>(LOWCMD_TOPIC).unwrap();
    let mut command = Values::low_cmd(7);
    command.sign();
    let image = command.c_image();

    let started = Instant::now();
    let mut received = Vec::new();
    let mut last_write = None::<Instant>;
    while received.len() < SAMPLES {
        if started.elapsed() > TIMEOUT {
            peer.fail(&format!(
                "the peer received {} of {SAMPLES} LowCmd_ in {TIMEOUT:?}",
                received.len()
            ));
        }
        if last_write.is_none_or(|at| at.elapsed() >= WRITE_PERIOD) {
            writer.write(&command).unwrap();
            last_write = Some(Instant::now());
        }
        let Some(line) = peer.next_line(Duration::from_millis(5)) else { continue };
        if let Some(bytes) = sample_bytes(&line, "lowcmd") {
            received.push(bytes);
        }
    }
    eprintln!("the peer had {SAMPLES} LowCmd_ after {:?}", started.elapsed());

    for bytes in &received {
        assert_eq!(bytes.len(), LOW_CMD_C_SIZE, "sizeof LowCmd_ in the peer");
        assert!(bytes[..] == image[..], "Cyclone's LowCmd_: {}", first_difference(bytes, &image));
        // The robot's check, on the bytes it has: the CRC of the first 202 words is the last.
        let (words, crc) = bytes.as_chunks::<4>();
        assert!(crc.is_empty());
        let (crc, words) = words.split_last().unwrap();
        assert_eq!(
            crc32_words(words.iter().map(|w| u32::from_le_bytes(*w))),
            u32::from_le_bytes(*crc)
        );
    }
    assert!(command.crc_ok());
    peer.finish();
}

#[test]
#[ignore = "needs CycloneDDS 0.10.2: apt install cyclonedds-dev cyclonedds-tools (.ci/run does)"]
fn lowstate_goes_both_ways_between_cyclone_and_tandem() {
    const DOMAIN: u16 = 42;
    let mut peer = Peer::start(DOMAIN, "lowstate");
    let dds = participant(DOMAIN);
    let mut reader = dds.reader::<LowState>(LOWSTATE_TOPIC).unwrap();
    let mut writer = dds.writer::<LowState>(LOWSTATE_TOPIC).unwrap();
    // Tandem's own state, which its reader may also see, has other values than the peer's.
    let mut ours = Values::low_state(500);
    ours.sign();
    let image = ours.c_image();

    let started = Instant::now();
    let mut theirs = None::<LowState>;
    let mut received = Vec::new();
    let mut last_write = None::<Instant>;
    while theirs.is_none() || received.len() < SAMPLES {
        if started.elapsed() > TIMEOUT {
            peer.fail(&format!(
                "in {TIMEOUT:?}, tandem {} the peer's LowState_ and the peer received {} of \
                 {SAMPLES} of tandem's",
                if theirs.is_some() { "received" } else { "did not receive" },
                received.len()
            ));
        }
        if received.len() < SAMPLES && last_write.is_none_or(|at| at.elapsed() >= WRITE_PERIOD) {
            writer.write(&ours).unwrap();
            last_write = Some(Instant::now());
        }
        if theirs.is_none() {
            match reader.wait(Duration::from_millis(5)).unwrap() {
                Some(state) if state != ours => theirs = Some(state),
                _ => {}
            }
        }
        let Some(line) = peer.next_line(Duration::from_millis(5)) else { continue };
        if let Some(bytes) = sample_bytes(&line, "lowstate") {
            received.push(bytes);
        }
    }
    eprintln!("both ways after {:?}", started.elapsed());

    // Cyclone → tandem: every field as the peer filled it.
    let got = theirs.unwrap();
    let want = Values::low_state(PEER_SEED);
    macro_rules! same_fields {
        ($($field:ident),* $(,)?) => {$(
            assert_eq!(got.$field, want.$field, concat!("LowState.", stringify!($field)));
        )*};
    }
    same_fields!(
        head,
        level_flag,
        frame_reserve,
        sn,
        version,
        bandwidth,
        imu_state,
        motor_state,
        bms_state,
        foot_force,
        foot_force_est,
        tick,
        wireless_remote,
        bit_flag,
        adc_reel,
        temperature_ntc1,
        temperature_ntc2,
        power_v,
        power_a,
        fan_frequency,
        reserve,
        crc,
    );
    assert_eq!(got, want);

    // Tandem → Cyclone: the C struct is the image tandem's CRC covers.
    for bytes in &received {
        assert_eq!(bytes.len(), LOW_STATE_C_SIZE, "sizeof LowState_ in the peer");
        assert!(bytes[..] == image[..], "Cyclone's LowState_: {}", first_difference(bytes, &image));
    }
    assert!(ours.crc_ok());
    peer.finish();
}
