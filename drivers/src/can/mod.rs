//! The Hubo CAN bus: the board protocol as pure values ([`codec`], [`frame`]) and the unit
//! conversions ([`scale`]) and the CAN joint tables of each robot variant ([`table`]).

pub mod backend;
pub mod bus;
pub mod codec;
pub mod cycle;
pub mod frame;
pub mod params;
pub mod scale;
pub mod table;
pub mod vboards;

pub use backend::{CanBackend, CanSettings};
pub use codec::{BoardFrame, BoardKind, DecodeError, EncodeError, JointStatus, PcFrame};
pub use cycle::{Cycle, Outbox};
pub use frame::CanFrame;
pub use table::CanTable;
