//! The Hubo CAN bus: the board protocol as pure values ([`codec`], [`frame`]) and the unit
//! conversions of the joint tables ([`scale`]).

pub mod codec;
pub mod frame;
pub mod scale;

pub use codec::{BoardFrame, BoardKind, DecodeError, EncodeError, JointStatus, PcFrame};
pub use frame::CanFrame;
