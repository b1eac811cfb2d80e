//! One module per subcommand.

pub mod bench;
pub mod cmd;
pub mod demo;
pub mod pose;
pub mod read;
pub mod view;
