//! One SocketCAN interface (`can0`, `vcan1`, ...) through the `socketcan` crate: send and receive
//! [`CanFrame`]s, with error frames reported as such. The only I/O in the CAN driver.

use std::io::ErrorKind;
use std::os::fd::AsRawFd;
use std::time::Duration;

use socketcan::{CanSocket, EmbeddedFrame, Frame, Socket, SocketOptions, StandardId};

use super::frame::CanFrame;

/// Error class bit of a bus-off error frame (`CAN_ERR_BUSOFF`).
pub const ERROR_BUS_OFF: u32 = 0x40;
/// Error class bit of a protocol violation (`CAN_ERR_PROT`).
pub const ERROR_PROTOCOL: u32 = 0x08;
/// Error class bit of a controller restarted after bus-off (`CAN_ERR_RESTARTED`).
pub const ERROR_RESTARTED: u32 = 0x100;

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
    /// Opens `name` (non-blocking) and asks the kernel for error frames too.
    pub fn open(name: &str) -> Result<Self, BusError> {
        let open = |source| BusError::Open {
            name: name.to_owned(),
            source,
        };
        let socket = CanSocket::open(name).map_err(open)?;
        socket.set_error_filter_accept_all().map_err(open)?;
        socket.set_nonblocking(true).map_err(open)?;
        Ok(Self {
            name: name.to_owned(),
            socket,
        })
    }

    /// The interface's name.
    pub fn name(&self) -> &str {
        &self.name
    }

    /// Sends one frame.
    pub fn send(&self, f: &CanFrame) -> Result<(), BusError> {
        let id = StandardId::new(f.id).expect("CanFrame ids are 11-bit");
        let frame =
            socketcan::CanFrame::new(id, f.bytes()).expect("CanFrame holds at most 8 bytes");
        self.socket
            .write_frame(&frame)
            .map_err(|source| BusError::Io {
                name: self.name.clone(),
                source,
            })
    }

    /// Sends an error frame of class `bits` (`ERROR_*`), as a controller reports a bus error.
    /// For tests and the virtual boards: on vcan the kernel delivers it like a real one.
    pub fn send_error(&self, bits: u32) -> Result<(), BusError> {
        let frame = socketcan::CanErrorFrame::new_error(bits, &[]).expect("no data");
        self.socket
            .write_frame(&frame)
            .map_err(|source| BusError::Io {
                name: self.name.clone(),
                source,
            })
    }

    /// The next frame, waiting at most `timeout`; `None` when nothing came.
    pub fn recv(&self, timeout: Duration) -> Result<Option<Received>, BusError> {
        match self.try_recv()? {
            Some(r) => Ok(Some(r)),
            None if timeout.is_zero() => Ok(None),
            None => {
                wait_readable([Some(self), None], timeout)?;
                self.try_recv()
            }
        }
    }

    /// The next frame if one is queued; never waits.
    pub fn try_recv(&self) -> Result<Option<Received>, BusError> {
        let frame = match self.socket.read_frame() {
            Ok(f) => f,
            Err(e) if matches!(e.kind(), ErrorKind::TimedOut | ErrorKind::WouldBlock) => {
                return Ok(None);
            }
            Err(source) => {
                return Err(BusError::Io {
                    name: self.name.clone(),
                    source,
                });
            }
        };
        Ok(Some(match frame {
            socketcan::CanFrame::Error(e) => Received::Error(e.error_bits()),
            socketcan::CanFrame::Data(d) if !d.is_extended() => {
                Received::Frame(CanFrame::new(d.raw_id() as u16, d.data()))
            }
            other => Received::Foreign { id: other.raw_id() },
        }))
    }
}

/// Sleeps until one of the buses has something to read (or an error to report) or `timeout`
/// passes; says which are ready. Nanosecond resolution (`ppoll`): the socketcan crate's own
/// timed read rounds to whole milliseconds, which turns sub-millisecond waits into busy loops.
pub fn wait_readable(
    buses: [Option<&CanBus>; 2],
    timeout: Duration,
) -> Result<[bool; 2], BusError> {
    let mut fds = [libc::pollfd {
        fd: -1,
        events: libc::POLLIN,
        revents: 0,
    }; 2];
    for (fd, bus) in fds.iter_mut().zip(buses) {
        if let Some(b) = bus {
            fd.fd = b.socket.as_raw_fd();
        }
    }
    let ts = libc::timespec {
        tv_sec: timeout.as_secs() as libc::time_t,
        tv_nsec: libc::c_long::from(timeout.subsec_nanos() as i32),
    };
    // SAFETY: `fds` is a valid array of two pollfds (fd -1 entries are ignored by the kernel),
    // `ts` a valid timespec, and no signal mask is passed.
    let n = unsafe { libc::ppoll(fds.as_mut_ptr(), 2, &ts, std::ptr::null()) };
    if n < 0 {
        let source = std::io::Error::last_os_error();
        if source.kind() == ErrorKind::Interrupted {
            return Ok([false; 2]);
        }
        let name = buses
            .iter()
            .flatten()
            .next()
            .map_or(String::new(), |b| b.name.clone());
        return Err(BusError::Io { name, source });
    }
    Ok([fds[0].revents != 0, fds[1].revents != 0])
}
