//! The recording thread: messages from many threads all reach the file, a failed disk is
//! reported, a dropped recorder still finishes its file, and a recording process that is
//! killed leaves a readable file: SIGKILL loses only the summary and the last interval's
//! messages, SIGTERM loses nothing.
//!
//! The process tests re-run this test binary as the recording child: `child_records_until_signalled`
//! does nothing unless `CHILD_FILE` is set in its environment.

mod common;

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::time::{Duration, Instant};
use tandem_shared::msg::Message;
use tandem_shared::msg::sensor_msgs::{Imu, JointState};
use tandem_shared::recorder::{
    Dropped, McapRecorder, RecorderError, RecorderOptions, RecorderThread, shutdown_flag,
};

/// A unique path in the temporary directory, removed when dropped.
struct TempFile(PathBuf);

impl TempFile {
    fn new(name: &str) -> Self {
        static COUNTER: AtomicUsize = AtomicUsize::new(0);
        let unique = COUNTER.fetch_add(1, Ordering::Relaxed);
        Self(
            std::env::temp_dir()
                .join(format!("tandem-shared-{name}-{}-{unique}.mcap", std::process::id())),
        )
    }
}

impl Drop for TempFile {
    fn drop(&mut self) {
        let _ = std::fs::remove_file(&self.0);
    }
}

/// A joint state that carries `i`, so that a message read back says which one it was.
fn joint_state(i: u64) -> JointState {
    let mut message = common::sample::<JointState>();
    message.header.stamp.nanosec = i as u32;
    message.position[0] = i as f64;
    message
}

/// Generous bound on waiting for another thread or process; only a hang reaches it.
const PATIENCE: Duration = Duration::from_secs(120);

#[test]
fn messages_from_several_threads_all_reach_the_file() {
    const THREADS: u64 = 4;
    const PER_TOPIC: u64 = 500;
    let file = TempFile::new("threads");
    // Room for every message at once, and for each thread's registration (one at a time):
    // nothing can be dropped however the threads interleave.
    let options = RecorderOptions {
        queue_capacity: (THREADS * PER_TOPIC * 2 + THREADS) as usize,
        flush_every: Duration::from_millis(5),
        ..Default::default()
    };
    let recorder = RecorderThread::spawn(&file.0, options).unwrap();

    std::thread::scope(|scope| {
        for robot in 0..THREADS {
            let handle = recorder.handle();
            std::thread::Builder::new()
                .name(format!("robot{robot}"))
                .spawn_scoped(scope, move || {
                    let states = handle.channel(&format!("/robot{robot}/joint_states")).unwrap();
                    let imu = handle.channel::<Imu>(&format!("/robot{robot}/imu")).unwrap();
                    for i in 0..PER_TOPIC {
                        handle.write(&states, i, &joint_state(i)).unwrap();
                        handle.write(&imu, i, &common::sample::<Imu>()).unwrap();
                    }
                })
                .unwrap();
        }
    });
    let summary = recorder.finish().unwrap();
    assert_eq!(summary.path, file.0);
    assert_eq!(summary.dropped, 0);
    let expected: BTreeMap<String, u64> = (0..THREADS)
        .flat_map(|r| [format!("/robot{r}/imu"), format!("/robot{r}/joint_states")])
        .map(|topic| (topic, PER_TOPIC))
        .collect();
    assert_eq!(summary.messages_per_topic, expected);

    let bytes = std::fs::read(&file.0).unwrap();
    let index = mcap::Summary::read(&bytes).unwrap().expect("a summary section");
    assert_eq!(index.stats.unwrap().message_count, THREADS * PER_TOPIC * 2);
    assert_eq!(index.channels.len(), (THREADS * 2) as usize);
    assert_eq!(index.schemas.len(), 2, "one schema per type, shared by the threads");
    assert!(index.chunk_indexes.len() > 1, "periodic flushes end chunks");

    // Per topic, the messages in the order one thread wrote them, sequence numbers counting.
    let mut read: BTreeMap<String, Vec<(u64, u32)>> = BTreeMap::new();
    for message in mcap::MessageStream::new(&bytes).unwrap() {
        let message = message.unwrap();
        if message.channel.topic.ends_with("/joint_states") {
            assert_eq!(JointState::from_cdr(&message.data), Ok(joint_state(message.log_time)));
        } else {
            assert_eq!(Imu::from_cdr(&message.data), Ok(common::sample::<Imu>()));
        }
        read.entry(message.channel.topic.clone())
            .or_default()
            .push((message.log_time, message.sequence));
    }
    let in_order: Vec<(u64, u32)> = (0..PER_TOPIC).map(|i| (i, i as u32)).collect();
    assert_eq!(read.len(), expected.len());
    for (topic, messages) in &read {
        assert_eq!(messages, &in_order, "{topic}");
    }
}

#[test]
fn handles_reject_duplicate_topics_and_foreign_channels() {
    let (file, other_file) = (TempFile::new("handle-errors"), TempFile::new("handle-other"));
    let recorder = RecorderThread::spawn(&file.0, RecorderOptions::default()).unwrap();
    let handle = recorder.handle();
    let imu = handle.channel::<Imu>("/imu").unwrap();
    assert_eq!(imu.topic(), "/imu");
    let error = handle.channel::<JointState>("/imu").unwrap_err();
    assert!(matches!(&error, RecorderError::DuplicateTopic { topic, .. } if topic == "/imu"));

    let mut other = McapRecorder::create(&other_file.0).unwrap();
    let foreign = other.channel::<Imu>("/imu").unwrap();
    assert_eq!(handle.write(&foreign, 0, &Imu::default()), Err(Dropped::ForeignChannel));
    assert_eq!(handle.write(&imu, 0, &Imu::default()), Ok(()));
    other.finish().unwrap();

    let summary = recorder.finish().unwrap();
    assert_eq!(summary.total_messages(), 1);
    assert_eq!(summary.dropped, 1);
    assert!(matches!(handle.channel::<Imu>("/late"), Err(RecorderError::Stopped { .. })));
    assert_eq!(handle.write(&imu, 1, &Imu::default()), Err(Dropped::Stopped));
}

#[test]
fn an_uncreatable_file_is_reported_by_spawn() {
    let path = std::env::temp_dir().join("tandem-shared-no-such-dir").join("x.mcap");
    let error = RecorderThread::spawn(&path, RecorderOptions::default()).unwrap_err();
    assert!(matches!(error, RecorderError::Create { .. }), "{error}");
}

/// `/dev/full` fails every write with ENOSPC: the first chunk, which the first registration
/// opens, cannot be written.
#[cfg(target_os = "linux")]
#[test]
fn a_full_disk_fails_registration() {
    let path = Path::new("/dev/full");
    if std::fs::OpenOptions::new().write(true).open(path).is_err() {
        eprintln!("skipped: {} cannot be opened", path.display());
        return;
    }
    let recorder = RecorderThread::spawn(path, RecorderOptions::default()).unwrap();
    let error = recorder.handle().channel::<JointState>("/joint_states").unwrap_err();
    assert!(matches!(error, RecorderError::Mcap { .. }), "{error}");
    assert!(error.to_string().contains("/dev/full"), "{error}");
    assert!(recorder.finish().is_err());
}

/// A file that stops growing part way (here the file size limit, `ulimit -f`, with SIGXFSZ
/// ignored so that writes past it fail with EFBIG instead of killing the process, as a full
/// disk fails them with ENOSPC): the writer thread keeps the error, handles drop from then on,
/// `finish` returns it, and the complete chunks before it still read.
#[cfg(unix)]
#[test]
fn a_write_failing_mid_recording_is_reported_by_finish() {
    let file = TempFile::new("efbig");
    // 128 blocks (of 512 or 1024 bytes, depending on the shell): several 10 ms chunks.
    let script = "trap '' XFSZ; ulimit -f 128 && exec \"$0\" \"$@\"";
    let child = Command::new("sh")
        .args(["-c", script])
        .arg(std::env::current_exe().unwrap())
        .args(child_args())
        .env(CHILD_FILE, &file.0)
        .stdout(Stdio::piped())
        .spawn()
        .unwrap();
    let output = child.wait_with_output().unwrap();
    let stdout = String::from_utf8(output.stdout).unwrap();
    assert!(output.status.success(), "{}: {stdout}", output.status);
    let report = child_report(&stdout, "failed ");
    assert!(report.contains("File too large"), "{report}");
    assert!(report.contains(&*file.0.to_string_lossy()), "{report}");

    let bytes = std::fs::read(&file.0).unwrap();
    assert!(!matches!(mcap::Summary::read(&bytes), Ok(Some(_))), "no room for a summary");
    assert!(!recovered_log_times(&bytes).is_empty());
}

#[test]
fn a_recorder_dropped_while_unwinding_still_finishes_its_file() {
    let file = TempFile::new("unwind");
    let path = file.0.clone();
    let unwound = std::panic::catch_unwind(move || {
        let recorder = RecorderThread::spawn(&path, RecorderOptions::default()).unwrap();
        let handle = recorder.handle();
        let states = handle.channel::<JointState>("/joint_states").unwrap();
        for i in 0..10 {
            handle.write(&states, i, &joint_state(i)).unwrap();
        }
        panic!("the control loop failed");
    });
    assert!(unwound.is_err());

    let bytes = std::fs::read(&file.0).unwrap();
    let index = mcap::Summary::read(&bytes).unwrap().expect("a summary section");
    assert_eq!(index.stats.unwrap().message_count, 10);
    assert_eq!(mcap::MessageStream::new(&bytes).unwrap().count(), 10);
}

// --- The recording child process -------------------------------------------------------------

/// Set to the file to record: makes `child_records_until_signalled` record.
const CHILD_FILE: &str = "TANDEM_RECORDER_CHILD_FILE";
const CHILD_TEST: &str = "child_records_until_signalled";
const CHILD_TOPIC: &str = "/follower/joint_states";

/// As a child (see [`spawn_child`]), records `joint_state(i)` at log time `i` for i = 0, 1, …
/// with small chunks until SIGINT or SIGTERM (or until writing fails), then finishes and prints
/// what it attempted and what the summary says (or the error). Without `CHILD_FILE` (an ordinary test run) it does nothing.
#[test]
fn child_records_until_signalled() {
    let Some(path) = std::env::var_os(CHILD_FILE) else { return };
    // Installed before the file exists, so a parent that has seen the file may signal.
    let stop = shutdown_flag().unwrap();
    let options = RecorderOptions { flush_every: Duration::from_millis(10), ..Default::default() };
    let recorder = RecorderThread::spawn(&path, options).unwrap();
    let handle = recorder.handle();
    let states = handle.channel::<JointState>(CHILD_TOPIC).unwrap();
    let start = Instant::now();
    let mut attempts = 0;
    // Bounded, so that a child whose parent died does not record forever.
    while !stop.load(Ordering::Relaxed) && !handle.is_failed() && start.elapsed() < PATIENCE {
        let _ = handle.write(&states, attempts, &joint_state(attempts));
        attempts += 1;
        std::thread::sleep(Duration::from_micros(200));
    }
    // Reached only by the mid-recording failure test, whose file stops growing.
    if handle.is_failed() {
        for t in attempts..attempts + 5 {
            assert_eq!(handle.write(&states, t, &joint_state(t)), Err(Dropped::Failed));
        }
        let dropped = handle.dropped();
        let error = recorder.finish().unwrap_err();
        assert!(matches!(error, RecorderError::Mcap { .. }), "{error}");
        assert!(dropped >= 5);
        println!("failed dropped={dropped} error={error}");
        return;
    }
    let summary = recorder.finish().unwrap();
    println!(
        "recorded attempts={attempts} written={} dropped={}",
        summary.total_messages(),
        summary.dropped
    );
}

/// The arguments that make this test binary run only [`child_records_until_signalled`].
fn child_args() -> [&'static str; 4] {
    ["--exact", CHILD_TEST, "--nocapture", "--test-threads=1"]
}

/// The child's report line after `prefix` (libtest may print it after the test's name).
fn child_report<'a>(stdout: &'a str, prefix: &str) -> &'a str {
    stdout
        .lines()
        .find_map(|line| line.split_once(prefix).map(|(_, report)| report))
        .unwrap_or_else(|| panic!("no report in {stdout:?}"))
}

/// This test binary, running only [`child_records_until_signalled`], recording to `file`.
fn spawn_child(file: &TempFile) -> Child {
    Command::new(std::env::current_exe().unwrap())
        .args(child_args())
        .env(CHILD_FILE, &file.0)
        .stdout(Stdio::piped())
        .spawn()
        .unwrap()
}

/// Complete chunk records at the start of `bytes`: a reader stops at the first incomplete one.
fn complete_chunks(bytes: &[u8]) -> usize {
    let Ok(reader) = mcap::read::LinearReader::new(bytes) else { return 0 };
    reader
        .map_while(Result::ok)
        .filter(|record| matches!(record, mcap::records::Record::Chunk { .. }))
        .count()
}

/// Waits until the child's file holds at least `chunks` complete chunks.
fn wait_for_chunks(child: &mut Child, file: &TempFile, chunks: usize) {
    let start = Instant::now();
    loop {
        let bytes = std::fs::read(&file.0).unwrap_or_default();
        if complete_chunks(&bytes) >= chunks {
            return;
        }
        if let Some(status) = child.try_wait().unwrap() {
            panic!("the recording child exited early: {status}");
        }
        if start.elapsed() > PATIENCE {
            let _ = child.kill();
            panic!("the child's file never reached {chunks} chunks");
        }
        std::thread::sleep(Duration::from_millis(10));
    }
}

/// The messages a streaming reader recovers, up to the first record it cannot read, each
/// checked to be the joint state its log time says. Returns their log times.
fn recovered_log_times(bytes: &[u8]) -> Vec<u64> {
    mcap::MessageStream::new(bytes)
        .unwrap()
        .map_while(Result::ok)
        .map(|message| {
            assert_eq!(message.channel.topic, CHILD_TOPIC);
            let decoded = JointState::from_cdr(&message.data).unwrap();
            assert_eq!(decoded, joint_state(message.log_time));
            message.log_time
        })
        .collect()
}

#[test]
fn a_killed_recording_keeps_its_complete_chunks() {
    let file = TempFile::new("sigkill");
    let mut child = spawn_child(&file);
    wait_for_chunks(&mut child, &file, 3);
    child.kill().unwrap(); // SIGKILL: no handler runs, nothing is finished.
    let status = child.wait().unwrap();
    assert!(!status.success(), "{status}");

    let bytes = std::fs::read(&file.0).unwrap();
    assert!(!matches!(mcap::Summary::read(&bytes), Ok(Some(_))), "a killed run has no summary");
    assert!(complete_chunks(&bytes) >= 3);
    let times = recovered_log_times(&bytes);
    assert!(!times.is_empty());
    // Written by one thread in order, so increasing; gaps only where the queue was full.
    assert!(times.windows(2).all(|w| w[0] < w[1]), "{times:?}");
}

#[test]
fn a_terminated_recording_finishes_with_every_message() {
    for signal in ["-TERM", "-INT"] {
        let file = TempFile::new("sigterm");
        let child = {
            let mut child = spawn_child(&file);
            wait_for_chunks(&mut child, &file, 3);
            let kill = Command::new("kill").args([signal, &child.id().to_string()]).status();
            assert!(kill.unwrap().success());
            child
        };
        let output = child.wait_with_output().unwrap();
        assert!(output.status.success(), "{signal}: {}", output.status);
        let stdout = String::from_utf8(output.stdout).unwrap();
        let report = child_report(&stdout, "recorded ");
        let field = |name: &str| -> u64 {
            let value = report.split(' ').find_map(|kv| kv.strip_prefix(name)).unwrap();
            value.strip_prefix('=').unwrap().parse().unwrap()
        };
        let (attempts, written, dropped) = (field("attempts"), field("written"), field("dropped"));
        assert_eq!(written + dropped, attempts, "{signal}: every write is written or dropped");

        let bytes = std::fs::read(&file.0).unwrap();
        let index = mcap::Summary::read(&bytes).unwrap().expect("a summary section");
        assert_eq!(index.stats.unwrap().message_count, written, "{signal}");
        let mut all = mcap::MessageStream::new(&bytes).unwrap();
        assert!(all.all(|message| message.is_ok()), "{signal}: the whole file reads");
        let times = recovered_log_times(&bytes);
        assert_eq!(times.len() as u64, written, "{signal}");
        assert!(times.windows(2).all(|w| w[0] < w[1]), "{signal}");
        if dropped == 0 {
            assert_eq!(times, (0..attempts).collect::<Vec<_>>(), "{signal}");
        }
    }
}
