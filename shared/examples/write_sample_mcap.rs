//! Writes an MCAP file with one message of every tandem message type, each on its own topic,
//! for checking the files against an independent reader:
//!
//! ```sh
//! cargo run -p tandem-shared --example write_sample_mcap -- /tmp/sample.mcap
//! python3 tests/python/check_cdr.py /tmp/sample.mcap
//! ```

// The samples the tests use, so that the peer check sees the same values.
#[path = "../tests/common/mod.rs"]
mod common;

use common::{Sample, Visitor};
use std::process::ExitCode;
use tandem_shared::recorder::{McapRecorder, RecorderError};

struct Record {
    recorder: McapRecorder,
    log_time_ns: u64,
    result: Result<(), RecorderError>,
}

impl Visitor for Record {
    fn visit<M: Sample>(&mut self, topic: &str, sample: M) {
        if self.result.is_ok() {
            self.log_time_ns += 1_000_000;
            let log_time_ns = self.log_time_ns;
            self.result = self
                .recorder
                .channel::<M>(topic)
                .and_then(|channel| self.recorder.write(&channel, log_time_ns, &sample));
        }
    }
}

fn main() -> ExitCode {
    let mut args = std::env::args_os().skip(1);
    let (Some(path), None) = (args.next(), args.next()) else {
        eprintln!("usage: write_sample_mcap OUTPUT.mcap");
        return ExitCode::from(2);
    };
    let run = || -> Result<_, RecorderError> {
        let recorder = McapRecorder::create(&path)?;
        let mut record =
            Record { recorder, log_time_ns: 1_754_000_000_000_000_000, result: Ok(()) };
        common::visit_samples(&mut record);
        record.result?;
        record.recorder.finish()
    };
    match run() {
        Ok(summary) => {
            println!(
                "wrote {} messages on {} topics to {}",
                summary.total_messages(),
                summary.messages_per_topic.len(),
                summary.path.display()
            );
            ExitCode::SUCCESS
        }
        Err(error) => {
            eprintln!("write_sample_mcap: {error}");
            ExitCode::FAILURE
        }
    }
}
