//! hubod's configuration: a TOML file, then command-line flags on top.
//!
//! Every key is documented in `daemon/hubod.example.toml` (the file `hubod --print-config` prints
//! for the defaults). Unknown keys, wrong types and out-of-range values are refused with the key's
//! name, the value and the limit.

use std::path::{Path, PathBuf};

use hubo_model::{FileError, SettingError};
use serde::{Deserialize, Serialize};

/// Which backend hubod drives.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "lowercase")]
pub enum BackendChoice {
    /// No physics: joints follow commands at their velocity limits.
    Kinematic,
    /// Physics simulation of our DRC-Hubo-class robot (rapier3d) in a scene.
    Sim,
    /// The Hubo boards on CAN (SocketCAN: can0/can1, or vcan0/vcan1 with hubo-vboards).
    Can,
}

/// How the loop keeps time.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "lowercase")]
pub enum ClockMode {
    /// Sleep to absolute deadlines on CLOCK_MONOTONIC.
    Realtime,
    /// No sleeping: each cycle advances robot time by one period, as fast as the CPU allows.
    Lockstep,
}

/// The whole configuration.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Config {
    /// Instance name: prefix of every service.
    pub instance: String,
    /// Loop period, s.
    pub period_s: f64,
    /// Backend.
    pub backend: BackendChoice,
    /// Joint table file; empty = the built-in DRC-Hubo table.
    pub limits_file: String,
    /// Clock mode.
    pub clock: ClockMode,
    /// Stop by itself after this much robot time, s; 0 = run until stopped.
    pub duration_s: f64,
    /// How long a command waits for the loop before it is refused as unanswered, s.
    pub command_timeout_s: f64,
    /// Scene file (TOML): the `sim` backend's world; every backend publishes it on the scene
    /// channel for viewers. Empty = a flat floor, robot standing at home.
    pub scene_file: String,
    /// Simulator settings.
    pub sim: hubo_model::sim::SimConfig,
    /// CAN table of the `can` backend: "drchubo", "huboplus", or a table file.
    pub can_table: String,
    /// Settings of the `can` backend.
    pub can: hubo_drivers::can::CanSettings,
    /// Reference filter.
    pub filter: FilterConfig,
    /// Safety layer.
    pub safety: SafetyConfig,
    /// How many clients each channel admits.
    pub channels: ChannelLimits,
    /// Real-time set-up.
    pub realtime: RealtimeConfig,
    /// State estimation (what controllers read: filtered velocity and FT, attitude, ZMP).
    pub estimate: hubo_control::EstimatorSettings,
    /// The walking controller (`hubo walk`): posture, timing, preview.
    pub walk: hubo_control::walk::WalkerSettings,
    /// Lock-step clients (`clock = "lockstep"`).
    pub lockstep: LockstepConfig,
}

/// `[lockstep]`: external controllers that hubod waits for, one state at a time.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct LockstepConfig {
    /// Clients to wait for before the first cycle (0: begin at once). A deterministic run of an
    /// external controller sets 1: its first state is the first state of the run.
    pub clients: u32,
    /// How long the first cycle waits for them, s; then hubod falls back to real time.
    pub join_timeout_s: f64,
    /// How long a cycle waits for a joined client's answer, s; then the client is dropped, its
    /// streams go stale and hold, and hubod falls back to real time until a client joins again.
    pub answer_timeout_s: f64,
}

impl Default for LockstepConfig {
    fn default() -> Self {
        Self {
            clients: 0,
            join_timeout_s: 60.0,
            answer_timeout_s: 2.0,
        }
    }
}

/// `[channels]`: ports per channel (iceoryx2 fixes them when hubod makes the services).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ChannelLimits {
    /// Reference senders at once (at most [`hubo_ipc::channels::MAX_REF_PUBLISHERS`]).
    pub max_ref_senders: usize,
    /// Command clients at once.
    pub max_command_clients: usize,
    /// Trajectory clients at once.
    pub max_traj_clients: usize,
    /// State readers at once.
    pub max_state_readers: usize,
}

impl Default for ChannelLimits {
    fn default() -> Self {
        Self {
            max_ref_senders: 16,
            max_command_clients: 16,
            max_traj_clients: 16,
            max_state_readers: 32,
        }
    }
}

/// `[filter]`
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct FilterConfig {
    /// Time constant of the first-order reference filter, s.
    pub time_constant_s: f64,
}

/// `[safety]`
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SafetyConfig {
    /// A streaming reference source silent for longer than this is held, s.
    pub ref_timeout_s: f64,
}

/// `[realtime]`
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RealtimeConfig {
    /// Run the loop thread under SCHED_FIFO.
    pub sched_fifo: bool,
    /// SCHED_FIFO priority, 1-99.
    pub priority: i32,
    /// mlockall(MCL_CURRENT | MCL_FUTURE).
    pub lock_memory: bool,
    /// Hold /dev/cpu_dma_latency at 0 while running.
    pub cpu_dma_latency: bool,
    /// Exit instead of warning when any of the above is not permitted.
    pub required: bool,
}

impl Default for Config {
    fn default() -> Self {
        Self {
            instance: hubo_ipc::channels::DEFAULT_INSTANCE.to_owned(),
            period_s: 0.01,
            backend: BackendChoice::Kinematic,
            limits_file: String::new(),
            clock: ClockMode::Realtime,
            duration_s: 0.0,
            command_timeout_s: 1.0,
            scene_file: String::new(),
            sim: hubo_model::sim::SimConfig::default(),
            can_table: "drchubo".into(),
            can: hubo_drivers::can::CanSettings::default(),
            filter: FilterConfig::default(),
            safety: SafetyConfig::default(),
            channels: ChannelLimits::default(),
            realtime: RealtimeConfig::default(),
            estimate: hubo_control::EstimatorSettings::default(),
            walk: hubo_control::walk::WalkerSettings::default(),
            lockstep: LockstepConfig::default(),
        }
    }
}

impl Default for FilterConfig {
    fn default() -> Self {
        Self {
            time_constant_s: 0.2,
        }
    }
}

impl Default for SafetyConfig {
    fn default() -> Self {
        Self { ref_timeout_s: 0.5 }
    }
}

impl Default for RealtimeConfig {
    fn default() -> Self {
        Self {
            sched_fifo: true,
            priority: 49,
            lock_memory: true,
            cpu_dma_latency: true,
            required: false,
        }
    }
}

/// A configuration that cannot be used: where in its file, or which key, value and limit.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ConfigError {
    /// Unreadable, not TOML, an unknown key or a wrong type: the file, line and key.
    #[error(transparent)]
    File(#[from] FileError),
    /// A value out of range (from the file or a flag).
    #[error(transparent)]
    Range(#[from] SettingError),
}

impl Config {
    /// Reads and checks a file.
    pub fn load(path: &Path) -> Result<Self, ConfigError> {
        let file = path.display().to_string();
        let text = std::fs::read_to_string(path).map_err(|e| FileError::unreadable(&file, &e))?;
        Self::parse(&text, &file)
    }

    /// Parses and checks TOML text; `file` names it in errors.
    pub fn parse(text: &str, file: &str) -> Result<Self, ConfigError> {
        let cfg: Config = toml::from_str(text).map_err(|e| {
            let offset = e.span().map_or(0, |s| s.start);
            FileError::toml(file, text, &e).field(key_near(text, offset, e.message()))
        })?;
        cfg.validate()?;
        Ok(cfg)
    }

    /// Checks ranges (also after flags changed values).
    pub fn validate(&self) -> Result<(), ConfigError> {
        fn range(
            key: &'static str,
            v: f64,
            lo: f64,
            hi: f64,
            limit: &'static str,
        ) -> Result<(), ConfigError> {
            if v.is_finite() && v >= lo && v <= hi {
                Ok(())
            } else {
                Err(SettingError::new(key, v, limit).into())
            }
        }
        range(
            "period_s",
            self.period_s,
            0.0005,
            1.0,
            "must be between 0.0005 and 1.0 s",
        )?;
        range(
            "filter.time_constant_s",
            self.filter.time_constant_s,
            1e-4,
            60.0,
            "must be between 0.0001 and 60 s",
        )?;
        range(
            "safety.ref_timeout_s",
            self.safety.ref_timeout_s,
            0.001,
            3600.0,
            "must be between 0.001 and 3600 s",
        )?;
        range(
            "duration_s",
            self.duration_s,
            0.0,
            1e7,
            "must be between 0 (run until stopped) and 1e7 s",
        )?;
        range(
            "command_timeout_s",
            self.command_timeout_s,
            0.01,
            60.0,
            "must be between 0.01 and 60 s",
        )?;
        range(
            "lockstep.clients",
            f64::from(self.lockstep.clients),
            0.0,
            hubo_ipc::wire::MAX_LOCKSTEP_CLIENTS as f64,
            "must be between 0 and 8 (the lock-step clients hubod tracks)",
        )?;
        range(
            "lockstep.join_timeout_s",
            self.lockstep.join_timeout_s,
            0.01,
            3600.0,
            "must be between 0.01 and 3600 s",
        )?;
        range(
            "lockstep.answer_timeout_s",
            self.lockstep.answer_timeout_s,
            0.001,
            60.0,
            "must be between 0.001 and 60 s",
        )?;
        if self.command_timeout_s < 2.0 * self.period_s {
            return Err(ConfigError::Range(SettingError {
                key: "command_timeout_s",
                value: self.command_timeout_s.to_string(),
                limit: "must be at least twice period_s (the loop answers commands once per cycle)",
            }));
        }
        let steps = self.period_s / self.sim.dt;
        if self.backend == BackendChoice::Sim
            && (steps.round() < 1.0 || (steps - steps.round()).abs() > 1e-6)
        {
            return Err(ConfigError::Range(SettingError {
                key: "sim.dt",
                value: self.sim.dt.to_string(),
                limit: "must divide period_s into a whole number of physics steps",
            }));
        }
        self.can.validate()?;
        // The replies are awaited inside the cycle: waiting longer than half of it would break the period.
        if self.backend == BackendChoice::Can && self.can.reply_timeout_s > 0.5 * self.period_s {
            return Err(ConfigError::Range(SettingError {
                key: "can.reply_timeout_s",
                value: self.can.reply_timeout_s.to_string(),
                limit: "must be at most half of period_s (replies are awaited inside the cycle)",
            }));
        }
        let c = &self.channels;
        for (key, v, hi, limit) in [
            (
                "channels.max_ref_senders",
                c.max_ref_senders,
                hubo_ipc::channels::MAX_REF_PUBLISHERS,
                "must be 1-64",
            ),
            (
                "channels.max_command_clients",
                c.max_command_clients,
                256,
                "must be 1-256",
            ),
            (
                "channels.max_traj_clients",
                c.max_traj_clients,
                256,
                "must be 1-256",
            ),
            (
                "channels.max_state_readers",
                c.max_state_readers,
                256,
                "must be 1-256",
            ),
        ] {
            if !(1..=hi).contains(&v) {
                return Err(SettingError::new(key, v, limit).into());
            }
        }
        if !(1..=99).contains(&self.realtime.priority) {
            return Err(ConfigError::Range(SettingError {
                key: "realtime.priority",
                value: self.realtime.priority.to_string(),
                limit: "must be 1-99",
            }));
        }
        hubo_ipc::Instance::new(&self.instance).map_err(|_| {
            ConfigError::Range(SettingError {
                key: "instance",
                value: self.instance.clone(),
                limit: "must be 1-32 letters, digits, '_' or '-'",
            })
        })?;
        self.estimate.validate()?;
        self.walk.validate()?;
        Ok(())
    }

    /// The scene file, if one is set.
    pub fn scene_path(&self) -> Option<PathBuf> {
        (!self.scene_file.is_empty()).then(|| PathBuf::from(&self.scene_file))
    }

    /// The joint table file, if one is set.
    pub fn limits_path(&self) -> Option<PathBuf> {
        (!self.limits_file.is_empty()).then(|| PathBuf::from(&self.limits_file))
    }
}

/// The key an error is about: named in the message (unknown field `x`), or the key on the line.
fn key_near(text: &str, offset: usize, message: &str) -> String {
    if let Some(rest) = message.strip_prefix("unknown field `")
        && let Some(end) = rest.find('`')
    {
        return rest[..end].to_owned();
    }
    let start = text[..offset.min(text.len())]
        .rfind('\n')
        .map_or(0, |i| i + 1);
    let line = text[start..].lines().next().unwrap_or("");
    line.split('=')
        .next()
        .unwrap_or("")
        .trim()
        .trim_matches(['[', ']'])
        .to_owned()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn example_file_is_the_defaults() {
        let text = include_str!("../hubod.example.toml");
        assert_eq!(
            Config::parse(text, "hubod.example.toml").unwrap(),
            Config::default()
        );
    }

    #[test]
    fn walk_settings_are_checked_by_key() {
        let e = Config::parse("[walk]\nhip_height = 0.95\n", "c.toml").unwrap_err();
        assert_eq!(
            e.to_string(),
            "walk.hip_height = 0.95: must be 0.6-0.87 m (the knees bent, the feet in reach)"
        );
        assert!(Config::parse("[walk]\nstride = 1\n", "c.toml").is_err());
    }

    #[test]
    fn channel_limits_are_checked_by_key() {
        let e = Config::parse("[channels]\nmax_ref_senders = 65\n", "c.toml").unwrap_err();
        assert_eq!(
            e.to_string(),
            "channels.max_ref_senders = 65: must be 1-64",
            "{e:?}"
        );
        let e = Config::parse("[channels]\nmax_state_readers = 0\n", "c.toml").unwrap_err();
        assert!(
            e.to_string().starts_with("channels.max_state_readers = 0"),
            "{e}"
        );
    }

    #[test]
    fn unknown_key_is_named() {
        let e = Config::parse("perod_s = 0.01\n", "c.toml").unwrap_err();
        assert!(
            matches!(&e, ConfigError::File(f) if f.field.as_deref() == Some("perod_s") && f.line == 1),
            "{e}"
        );
        let e = Config::parse("[filter]\ntau = 0.1\n", "c.toml").unwrap_err();
        assert!(
            matches!(&e, ConfigError::File(f) if f.field.as_deref() == Some("tau") && f.line == 2),
            "{e}"
        );
    }

    #[test]
    fn wrong_type_is_named() {
        let e =
            Config::parse("backend = \"kinematic\"\nperiod_s = \"fast\"\n", "c.toml").unwrap_err();
        assert!(
            matches!(&e, ConfigError::File(f) if f.field.as_deref() == Some("period_s") && f.line == 2),
            "{e}"
        );
        assert!(e.to_string().contains("period_s"), "{e}");
        let e = Config::parse("backend = \"warp\"\n", "c.toml").unwrap_err();
        assert!(e.to_string().contains("backend"), "{e}");
    }

    #[test]
    fn out_of_range_names_key_value_and_limit() {
        let e = Config::parse("period_s = -0.01\n", "c.toml").unwrap_err();
        assert_eq!(
            e.to_string(),
            "period_s = -0.01: must be between 0.0005 and 1.0 s"
        );
        let e = Config::parse("[filter]\ntime_constant_s = 0\n", "c.toml").unwrap_err();
        assert!(
            e.to_string().starts_with("filter.time_constant_s = 0"),
            "{e}"
        );
        let e = Config::parse("[realtime]\npriority = 120\n", "c.toml").unwrap_err();
        assert!(e.to_string().starts_with("realtime.priority = 120"), "{e}");
        let e = Config::parse("instance = \"a b\"\n", "c.toml").unwrap_err();
        assert!(e.to_string().starts_with("instance = a b"), "{e}");
        let e = Config::parse("[can]\nreply_timeout_s = 2.0\n", "c.toml").unwrap_err();
        assert_eq!(
            e.to_string(),
            "can.reply_timeout_s = 2: must be between 0.0001 and 0.5 s"
        );
        let e = Config::parse(
            "backend = \"can\"\n[can]\nreply_timeout_s = 0.006\n",
            "c.toml",
        )
        .unwrap_err();
        assert_eq!(
            e.to_string(),
            "can.reply_timeout_s = 0.006: must be at most half of period_s (replies are awaited inside the cycle)"
        );
        assert!(
            Config::parse(
                "backend = \"can\"\nperiod_s = 0.1\n[can]\nreply_timeout_s = 0.05\n",
                "c.toml"
            )
            .is_ok()
        );
        let e = Config::parse("command_timeout_s = 0\n", "c.toml").unwrap_err();
        assert_eq!(
            e.to_string(),
            "command_timeout_s = 0: must be between 0.01 and 60 s"
        );
        let e = Config::parse("period_s = 0.5\ncommand_timeout_s = 0.9\n", "c.toml").unwrap_err();
        assert_eq!(
            e.to_string(),
            "command_timeout_s = 0.9: must be at least twice period_s (the loop answers commands once per cycle)"
        );
        assert!(Config::parse("period_s = 0.5\ncommand_timeout_s = 1.0\n", "c.toml").is_ok());
        let e = Config::parse("[can]\ndrc_finger_gain_a_per_rad = -1\n", "c.toml").unwrap_err();
        assert!(
            e.to_string()
                .starts_with("can.drc_finger_gain_a_per_rad = -1"),
            "{e}"
        );
        let e = Config::parse("[can]\nbuses = [\"can0\", \"\"]\n", "c.toml").unwrap_err();
        assert!(e.to_string().starts_with("can.buses = ''"), "{e}");
    }
}
