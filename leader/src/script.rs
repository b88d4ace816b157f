//! A scripted leader: a timed list of velocity commands, held from each step's time until the
//! next step's. Scripts are TOML:
//!
//! ```toml
//! [[step]]
//! at_s = 0.0         # when this command starts [s], strictly increasing, the first at 0
//! vx_mps = 0.3       # forward [m/s]
//! vy_mps = 0.0       # leftward [m/s] (optional, default 0)
//! yaw_rate_radps = 0 # yaw rate [rad/s] (optional, default 0)
//! ```

use serde::Deserialize;
use std::path::Path;
use tandem_shared::command::VelocityCommand;

/// Why a script was rejected.
#[derive(Debug, thiserror::Error)]
pub enum ScriptError {
    /// The file could not be read.
    #[error("cannot read script {path}: {source}")]
    Io {
        /// The path given.
        path: String,
        /// The operating system's error.
        source: std::io::Error,
    },
    /// The TOML does not have the script's shape (unknown key, wrong type, missing key).
    #[error("{origin}: {source}")]
    Toml {
        /// File name.
        origin: String,
        /// The TOML parser's error, with the key and position.
        source: toml::de::Error,
    },
    /// A value is out of range.
    #[error("{origin}: step {step}: {problem}")]
    Invalid {
        /// File name.
        origin: String,
        /// 1-based step number.
        step: usize,
        /// What is wrong.
        problem: String,
    },
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct ScriptFile {
    step: Vec<StepSpec>,
}

/// One `[[step]]` as written in a script (also a scenario's `[[robot.command]]`), before
/// validation.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct StepSpec {
    /// When the command starts [s].
    pub at_s: f64,
    /// Forward velocity [m/s].
    #[serde(default)]
    pub vx_mps: f64,
    /// Leftward velocity [m/s].
    #[serde(default)]
    pub vy_mps: f64,
    /// Yaw rate [rad/s].
    #[serde(default)]
    pub yaw_rate_radps: f64,
}

/// One step of a script.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Step {
    /// Start time [s] from the start of the script.
    pub at_s: f64,
    /// The command held from `at_s` on.
    pub command: VelocityCommand,
}

/// A validated script: at least one step, the first at 0 s, times strictly increasing, every
/// value finite.
#[derive(Debug, Clone, PartialEq)]
pub struct CommandScript {
    steps: Vec<Step>,
}

impl CommandScript {
    /// Parses a script; `origin` names it in errors.
    pub fn parse(text: &str, origin: &str) -> Result<Self, ScriptError> {
        let file: ScriptFile = toml::from_str(text)
            .map_err(|source| ScriptError::Toml { origin: origin.to_string(), source })?;
        Self::from_specs(&file.step, origin)
    }

    /// Validates steps as written (a script's `[[step]]`, a scenario's `[[robot.command]]`).
    pub fn from_specs(specs: &[StepSpec], origin: &str) -> Result<Self, ScriptError> {
        let steps = specs
            .iter()
            .map(|s| Step {
                at_s: s.at_s,
                command: VelocityCommand { vx: s.vx_mps, vy: s.vy_mps, yaw_rate: s.yaw_rate_radps },
            })
            .collect();
        Self::from_steps(steps, origin)
    }

    /// Validates steps already in command form; `origin` names
    /// them in errors.
    pub fn from_steps(steps: Vec<Step>, origin: &str) -> Result<Self, ScriptError> {
        let invalid = |step: usize, problem: String| ScriptError::Invalid {
            origin: origin.to_string(),
            step,
            problem,
        };
        if steps.is_empty() {
            return Err(invalid(1, "a script needs at least one [[step]]".into()));
        }
        for (i, s) in steps.iter().enumerate() {
            if !s.at_s.is_finite() || !s.command.is_finite() {
                return Err(invalid(i + 1, "every value must be finite".into()));
            }
            if i == 0 && s.at_s != 0.0 {
                return Err(invalid(1, format!("the first step must be at 0 s, not {} s", s.at_s)));
            }
            if i > 0 && s.at_s <= steps[i - 1].at_s {
                return Err(invalid(
                    i + 1,
                    format!(
                        "at_s = {} does not come after the previous step's {}",
                        s.at_s,
                        steps[i - 1].at_s
                    ),
                ));
            }
        }
        Ok(Self { steps })
    }

    /// Reads and parses a script file.
    pub fn from_file(path: &Path) -> Result<Self, ScriptError> {
        let origin = path.display().to_string();
        let text = std::fs::read_to_string(path)
            .map_err(|source| ScriptError::Io { path: origin.clone(), source })?;
        Self::parse(&text, &origin)
    }

    /// The steps in time order.
    pub fn steps(&self) -> &[Step] {
        &self.steps
    }

    /// The command in force at time `t` [s]; before 0 s, the first step's.
    pub fn command_at(&self, t: f64) -> VelocityCommand {
        let after = self.steps.partition_point(|s| s.at_s <= t);
        self.steps[after.saturating_sub(1)].command
    }

    /// The time of the last step [s].
    pub fn last_step_s(&self) -> f64 {
        self.steps.last().map_or(0.0, |s| s.at_s)
    }

    /// The script as a file [`CommandScript::parse`] reads back to the same script.
    pub fn to_toml(&self) -> String {
        let mut text = String::new();
        for step in &self.steps {
            let c = step.command;
            // `{:?}` prints the shortest text that reads back to the same f64.
            text.push_str(&format!(
                "[[step]]\nat_s = {:?}\nvx_mps = {:?}\nvy_mps = {:?}\nyaw_rate_radps = {:?}\n\n",
                step.at_s, c.vx, c.vy, c.yaw_rate
            ));
        }
        text
    }
}

#[cfg(test)]
mod tests {
    #[test]
    fn a_script_written_out_reads_back_the_same() {
        let text =
            "[[step]]\nat_s = 0.0\n[[step]]\nat_s = 1.5\nvx_mps = 0.1\nyaw_rate_radps = -0.3\n";
        let script = super::CommandScript::parse(text, "test").unwrap();
        let again = super::CommandScript::parse(&script.to_toml(), "written").unwrap();
        assert_eq!(again, script);
    }

    use super::*;

    const SCRIPT: &str = "
[[step]]
at_s = 0.0

[[step]]
at_s = 1.5
vx_mps = 0.5

[[step]]
at_s = 4.0
vy_mps = -0.2
yaw_rate_radps = 0.3
";

    #[test]
    fn commands_hold_until_the_next_step() {
        let script = CommandScript::parse(SCRIPT, "test.toml").unwrap();
        assert_eq!(script.command_at(-1.0), VelocityCommand::STOP);
        assert_eq!(script.command_at(1.4999), VelocityCommand::STOP);
        assert_eq!(script.command_at(1.5).vx, 0.5);
        assert_eq!(script.command_at(3.9).vx, 0.5);
        let last = script.command_at(100.0);
        assert_eq!((last.vx, last.vy, last.yaw_rate), (0.0, -0.2, 0.3));
        assert_eq!(script.last_step_s(), 4.0);
    }

    #[test]
    fn bad_scripts_name_the_step_and_the_problem() {
        let cases = [
            ("[[step]]\nat_s = 0.0\nspeed = 1", "unknown field `speed`"),
            ("[[step]]\nat_s = 'soon'", "at_s"),
            ("[[step]]\nat_s = 0.5", "step 1: the first step must be at 0 s"),
            ("[[step]]\nat_s = 0.0\n[[step]]\nat_s = 0.0", "step 2: at_s = 0 does not come after"),
            ("[[step]]\nat_s = 0.0\nvx_mps = nan", "step 1: every value must be finite"),
            ("step = []", "at least one [[step]]"),
        ];
        for (text, expected) in cases {
            let err = CommandScript::parse(text, "bad.toml").unwrap_err().to_string();
            assert!(err.starts_with("bad.toml"), "{err}");
            assert!(err.contains(expected), "expected '{expected}' in: {err}");
        }
    }
}
