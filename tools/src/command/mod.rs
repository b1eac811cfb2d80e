//! One module per subcommand.

pub mod bench;
pub mod bench_ik;
pub mod bench_remote;
pub mod board;
pub mod climb;
pub mod cmd;
pub mod console;
pub mod demo;
pub mod experiment;
pub mod jitter;
pub mod ladder;
pub mod pose;
pub mod read;
pub mod record;
pub mod remote;
pub mod stability;
pub mod top;
pub mod traj;
pub mod view;
pub mod viz;
pub mod walk;
