//! Command-line parsing helpers for the `tandem-follower` binary.

use tandem_shared::robot::JOINT_NAMES;

use crate::{Quadruped, Vector12};

/// Why a list of numbers on the command line was refused.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum NumbersError {
    /// Not as many items as wanted.
    #[error("expected {expected} comma-separated numbers, got {got}")]
    Count {
        /// How many are wanted.
        expected: usize,
        /// How many were given.
        got: usize,
    },
    /// An item is not a number.
    #[error("item {item} ('{text}') is not a number")]
    NotANumber {
        /// The item's position, from 1.
        item: usize,
        /// What it says.
        text: String,
    },
    /// An item is infinite or NaN.
    #[error("item {item} is {text}: every value must be finite")]
    NotFinite {
        /// The item's position, from 1.
        item: usize,
        /// What it says.
        text: String,
    },
}

/// Parses exactly `N` comma-separated finite numbers, e.g. `0,0.9,-1.8`.
pub fn parse_numbers<const N: usize>(text: &str) -> Result<[f64; N], NumbersError> {
    let items: Vec<&str> = text.split(',').map(str::trim).collect();
    if items.len() != N {
        return Err(NumbersError::Count { expected: N, got: items.len() });
    }
    let mut out = [0.0; N];
    for (i, item) in items.iter().enumerate() {
        let (item_number, text) = (i + 1, item.to_string());
        let value: f64 = item
            .parse()
            .map_err(|_| NumbersError::NotANumber { item: item_number, text: text.clone() })?;
        if !value.is_finite() {
            return Err(NumbersError::NotFinite { item: item_number, text });
        }
        out[i] = value;
    }
    Ok(out)
}

/// A joint angle outside its range.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{joint} = {value} rad is outside its range [{lower}, {upper}]")]
pub struct JointLimitError {
    /// The joint's name.
    pub joint: &'static str,
    /// The angle given [rad].
    pub value: f64,
    /// Its lower limit [rad].
    pub lower: f64,
    /// Its upper limit [rad].
    pub upper: f64,
}

/// Checks joint angles against the model's position limits; the error names the joint.
pub fn check_joint_limits(quad: &Quadruped, joints: &Vector12) -> Result<(), JointLimitError> {
    match quad.limit_violation(joints) {
        None => Ok(()),
        Some((i, value)) => {
            let l = quad.limits[i];
            Err(JointLimitError { joint: JOINT_NAMES[i], value, lower: l.lower, upper: l.upper })
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn numbers_parse_and_bad_ones_are_named() {
        assert_eq!(parse_numbers::<3>(" 1, -2.5,3e-1 "), Ok([1.0, -2.5, 0.3]));
        assert_eq!(
            parse_numbers::<3>("1,2").unwrap_err(),
            NumbersError::Count { expected: 3, got: 2 }
        );
        let not_a_number = parse_numbers::<3>("1,x,3").unwrap_err();
        assert_eq!(not_a_number, NumbersError::NotANumber { item: 2, text: "x".into() });
        assert!(not_a_number.to_string().contains("item 2 ('x')"));
        assert!(parse_numbers::<3>("1,2,NaN").unwrap_err().to_string().contains("finite"));
        assert_eq!(
            parse_numbers::<2>("inf,1").unwrap_err(),
            NumbersError::NotFinite { item: 1, text: "inf".into() }
        );
    }

    #[test]
    fn limits_name_the_joint() {
        let quad = Quadruped::go2();
        let mut joints = Vector12::from_fn(|i, _| [0.0, 0.9, -1.8][i % 3]);
        assert!(check_joint_limits(&quad, &joints).is_ok());
        joints[5] = -0.5;
        let err = check_joint_limits(&quad, &joints).unwrap_err();
        assert_eq!((err.joint, err.value), ("FR_calf_joint", -0.5));
        assert!(err.to_string().starts_with("FR_calf_joint = -0.5"), "{err}");
    }
}

/// The arguments of `tandem-follower run`, parsed by the binary.
#[derive(Debug, Clone, clap::Args)]
pub struct RunArgs {
    /// This robot's name: the keys it answers on, and its certificate's name with --tls-dir.
    #[arg(long, default_value = "follower")]
    pub name: String,
    /// The team, its certificates and the program serving this robot (only it may send the
    /// robot's sensors; without --bridge, no peer may).
    #[command(flatten)]
    pub common: tandem_shared::cli::CommonArgs,
    /// Endpoints to listen on for the leader (the follower listens, the leader dials).
    #[arg(long, value_name = "ENDPOINT", default_value = "tcp/127.0.0.1:7447")]
    pub listen: Vec<String>,
    /// Endpoints to dial: the robot (a simulator serving it with `tandem-scenarios run
    /// --distributed`).
    #[arg(long, value_name = "ENDPOINT")]
    pub connect: Vec<String>,
    /// The paired leader's certificate name: only it may command this robot (required with
    /// --tls-dir, and only possible with it).
    #[arg(long, value_name = "NAME")]
    pub leader: Option<String>,
    /// A configuration file over the defaults (`follower/follower.default.toml` documents every key).
    #[arg(long, value_name = "FILE")]
    pub config: Option<std::path::PathBuf>,
    /// One configuration value over the file, e.g. `--set gait.period_s=0.35` (repeatable).
    #[arg(long = "set", value_name = "KEY=VALUE")]
    pub overrides: Vec<String>,
    /// Record the run's telemetry to this MCAP file.
    #[arg(long, value_name = "FILE")]
    pub record: Option<std::path::PathBuf>,
    /// With --record: record the sensors and the joint command of every N-th control tick
    /// (1: every tick, what a replay needs; 0: none).
    #[arg(long, value_name = "N", default_value_t = 1)]
    pub record_every: u64,
    /// The live view of the recording (needs --record).
    #[command(flatten)]
    pub live: tandem_shared::cli::LiveArgs,
    /// Stop after this long on the robot's clock [s]; run until SIGINT otherwise.
    #[arg(long, value_name = "SECONDS")]
    pub duration_s: Option<f64>,
    /// The robot to drive.
    #[command(flatten)]
    pub port: RobotArgs,
}

/// Which robot: a simulated one over Zenoh, or a Go2 over DDS.
#[derive(Debug, Clone, clap::Args)]
pub struct RobotArgs {
    /// `zenoh`: a robot served over Zenoh (the scenario runner's); `go2`: a Go2 over DDS on
    /// --iface.
    #[arg(long, value_enum, default_value_t = RobotKind::Zenoh)]
    pub robot: RobotKind,
    /// With --robot go2: the network interface wired to the robot (DDS uses only this one).
    #[arg(long, value_name = "IFACE")]
    pub iface: Option<String>,
    /// With --robot go2: the DDS domain (0 on a real Go2; 1 for its simulated twin).
    #[arg(long, default_value_t = 0)]
    pub domain: u16,
    /// With --robot go2: the robot hangs in a harness, so engaging skips the lying check.
    #[arg(long)]
    pub hung: bool,
}

/// The kinds of robot `tandem-follower run` drives.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum RobotKind {
    /// A robot served over Zenoh.
    Zenoh,
    /// A Unitree Go2 over DDS.
    Go2,
}

impl RobotArgs {
    /// The robot port these flags choose; the Go2 flags are refused without `--robot go2`.
    pub fn choice(&self) -> anyhow::Result<crate::process::runtime::RobotChoice> {
        use crate::process::go2::Go2Options;
        use crate::process::runtime::RobotChoice;
        match (self.robot, &self.iface) {
            (RobotKind::Zenoh, None) if !self.hung && self.domain == 0 => Ok(RobotChoice::Zenoh),
            (RobotKind::Zenoh, _) => {
                anyhow::bail!("--iface, --domain and --hung are for --robot go2")
            }
            (RobotKind::Go2, None) => anyhow::bail!(
                "--robot go2 needs --iface IFACE: the network interface wired to the robot"
            ),
            (RobotKind::Go2, Some(iface)) => Ok(RobotChoice::Go2(Go2Options {
                interface: iface.clone(),
                domain: self.domain,
                hung: self.hung,
            })),
        }
    }
}

impl RunArgs {
    /// The configuration: defaults, then the file, then each `--set`.
    pub fn follower_config(&self) -> anyhow::Result<crate::config::FollowerConfig> {
        use crate::config::FollowerConfig;
        let mut layers = Vec::new();
        if let Some(path) = &self.config {
            let origin = path.display().to_string();
            let text = std::fs::read_to_string(path)
                .map_err(|e| anyhow::anyhow!("cannot read config {origin}: {e}"))?;
            layers.push((origin.clone(), FollowerConfig::parse_layer(&text, &origin)?));
        }
        for text in &self.overrides {
            layers.push((format!("--set {text}"), FollowerConfig::parse_override(text)?));
        }
        let layers: Vec<(&str, toml::Table)> =
            layers.iter().map(|(name, table)| (name.as_str(), table.clone())).collect();
        let config = FollowerConfig::layered(&layers)?;
        config.validate()?;
        Ok(config)
    }

    /// The network and recording options.
    pub fn runtime_options(&self) -> anyhow::Result<crate::process::runtime::RuntimeOptions> {
        use tandem_shared::transport::TransportConfig;
        if self.duration_s.is_some_and(|d| !(d.is_finite() && d > 0.0)) {
            anyhow::bail!("--duration-s: expected a positive number of seconds");
        }
        use tandem_shared::transport::{Access, Pairing};
        // A folder holding the CA key, another node's key, or a key others may read is refused.
        let tls = self.common.tls(&self.name)?;
        match (&self.common.tls_dir, &self.leader) {
            (Some(_), None) => anyhow::bail!(
                "--tls-dir needs --leader NAME: over TLS the follower obeys only its paired leader"
            ),
            (Some(_), Some(_)) if !self.connect.is_empty() && self.common.bridge.is_none() => {
                anyhow::bail!(
                    "--connect over TLS needs --bridge NAME: the certificate name of the program \
                     serving this robot (the simulator's is sim), the only one whose sensors it takes"
                )
            }
            (None, Some(_)) => anyhow::bail!(
                "--leader needs --tls-dir: the leader is known by its certificate, which plain TCP does not carry"
            ),
            _ => {}
        }
        let access = self.leader.as_ref().map(|leader| Access {
            me: self.name.clone(),
            pairings: vec![Pairing {
                follower: self.name.clone(),
                leader: leader.clone(),
                bridge: self.common.bridge.clone(),
                drives: None,
            }],
        });
        let transport = TransportConfig {
            team: self.common.team.clone(),
            listen: self.listen.clone(),
            connect: self.connect.clone(),
            tls,
            access,
        };
        // Checked now, for a clear message before anything starts.
        transport.zenoh_config()?;
        if let Some(path) = self.record.as_ref().filter(|path| path.exists()) {
            anyhow::bail!(
                "--record {}: the file exists; refusing to overwrite a recording",
                path.display()
            );
        }
        if self.live.live.is_some() && self.record.is_none() {
            anyhow::bail!("--live serves the run's recording: give --record FILE too");
        }
        Ok(crate::process::runtime::RuntimeOptions {
            live: self.live.options(&self.name)?,
            robot: self.name.clone(),
            transport,
            record: self.record.clone(),
            duration_s: self.duration_s,
            record_every: self.record_every,
            port: self.port.choice()?,
        })
    }
}
