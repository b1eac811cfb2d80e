//! One SocketCAN interface (`can0`, `vcan1`, ...) through the `socketcan` crate: send and receive
//! [`CanFrame`]s, with error frames reported as such. The only I/O in the CAN driver.

use std::io::ErrorKind;
use std::time::Duration;

use socketcan::{CanSocket, EmbeddedFrame, Frame, Socket, SocketOptions, StandardId};

use super::frame::CanFrame;

/// What came off the bus.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Received {
    /// A standard data frame.
    Frame(CanFrame),
    /// An error frame from the controller (its error class bits, `CAN_ERR_*`).
    Error(u32),
    /// A frame no Hubo board sends (extended identifier, remote request, CAN FD).
    Foreign {
        /// Raw identifier.
        id: u32,
    },
}

/// A bus that cannot be used.
#[derive(Debug, thiserror::Error)]
pub enum BusError {
    /// Opening failed (no such interface, no CAN in this kernel, no permission).
    #[error("CAN interface {name}: {source}")]
    Open {
        /// Interface.
        name: String,
        /// Why.
        source: std::io::Error,
    },
    /// Reading or writing failed (the interface went down, buffer full, bus-off).
    #[error("CAN interface {name}: {source}")]
    Io {
        /// Interface.
        name: String,
        /// Why.
        source: std::io::Error,
    },
}

/// An open CAN interface.
pub struct CanBus {
    name: String,
    socket: CanSocket,
}

impl CanBus {
    /// Opens `name` and asks the kernel for error frames too.
    pub fn open(name: &str) -> Result<Self, BusError> {
        let open = |source| BusError::Open { name: name.to_owned(), source };
        let socket = CanSocket::open(name).map_err(open)?;
        socket.set_error_filter_accept_all().map_err(open)?;
        Ok(Self { name: name.to_owned(), socket })
    }

    /// The interface's name.
    pub fn name(&self) -> &str {
        &self.name
    }

    /// Sends one frame.
    pub fn send(&self, f: &CanFrame) -> Result<(), BusError> {
        let id = StandardId::new(f.id).expect("CanFrame ids are 11-bit");
        let frame = socketcan::CanFrame::new(id, f.bytes()).expect("CanFrame holds at most 8 bytes");
        self.socket.write_frame(&frame).map_err(|source| BusError::Io { name: self.name.clone(), source })
    }

    /// The next frame, waiting at most `timeout`; `None` when nothing came.
    pub fn recv(&self, timeout: Duration) -> Result<Option<Received>, BusError> {
        let frame = match self.socket.read_frame_timeout(timeout) {
            Ok(f) => f,
            Err(e) if matches!(e.kind(), ErrorKind::TimedOut | ErrorKind::WouldBlock) => return Ok(None),
            Err(source) => return Err(BusError::Io { name: self.name.clone(), source }),
        };
        Ok(Some(match frame {
            socketcan::CanFrame::Error(e) => Received::Error(e.error_bits()),
            socketcan::CanFrame::Data(d) if !d.is_extended() => Received::Frame(CanFrame::new(d.raw_id() as u16, d.data())),
            other => Received::Foreign { id: other.raw_id() },
        }))
    }
}
