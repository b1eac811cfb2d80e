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

/// A network interface's name (at most 15 bytes, Linux's `IFNAMSIZ` less the NUL), kept inline
/// so that errors carrying it are `Copy` and never allocate, even on the loop's failure path.
#[derive(Clone, Copy, PartialEq, Eq)]
pub struct IfName {
    bytes: [u8; 15],
    len: u8,
}

impl IfName {
    /// `name`, or `None` if it is empty or longer than 15 bytes.
    pub fn new(name: &str) -> Option<Self> {
        let b = name.as_bytes();
        if b.is_empty() || b.len() > 15 {
            return None;
        }
        let mut bytes = [0; 15];
        bytes[..b.len()].copy_from_slice(b);
        Some(Self {
            bytes,
            len: b.len() as u8,
        })
    }

    /// The name.
    pub fn as_str(&self) -> &str {
        // Made from a &str, cut nowhere: valid UTF-8.
        std::str::from_utf8(&self.bytes[..usize::from(self.len)]).unwrap_or("?")
    }
}

impl std::fmt::Display for IfName {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.as_str())
    }
}

impl std::fmt::Debug for IfName {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{:?}", self.as_str())
    }
}

/// An OS error number with its text when shown (`No such device (os error 19)`): `Copy`, so a
/// bus error allocates nothing until someone prints it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Errno(pub i32);

impl Errno {
    fn of(e: &std::io::Error) -> Self {
        // Errors the socketcan crate makes itself carry no errno: EIO stands for them.
        Self(e.raw_os_error().unwrap_or(libc::EIO))
    }
}

impl std::fmt::Display for Errno {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        std::io::Error::from_raw_os_error(self.0).fmt(f)
    }
}

/// A bus that cannot be used: the interface and the OS's reason.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
pub enum BusError {
    /// The name is empty or longer than 15 bytes (its length).
    #[error("an interface name has 1-15 characters, not {0}")]
    BadName(usize),
    /// Opening failed (no such interface, no CAN in this kernel, no permission).
    #[error("CAN interface {name}: {errno}")]
    Open {
        /// Interface.
        name: IfName,
        /// Why.
        errno: Errno,
    },
    /// Reading or writing failed (the interface went down, buffer full, bus-off).
    #[error("CAN interface {name}: {errno}")]
    Io {
        /// Interface.
        name: IfName,
        /// Why.
        errno: Errno,
    },
}

/// An open CAN interface.
pub struct CanBus {
    name: IfName,
    socket: CanSocket,
}

impl CanBus {
    /// Opens `name` (non-blocking) and asks the kernel for error frames too.
    pub fn open(name: &str) -> Result<Self, BusError> {
        let Some(ifname) = IfName::new(name) else {
            return Err(BusError::BadName(name.len()));
        };
        let open = |source: std::io::Error| BusError::Open {
            name: ifname,
            errno: Errno::of(&source),
        };
        let socket = CanSocket::open(name).map_err(open)?;
        socket.set_error_filter_accept_all().map_err(open)?;
        socket.set_nonblocking(true).map_err(open)?;
        Ok(Self {
            name: ifname,
            socket,
        })
    }

    /// The interface's name.
    pub fn name(&self) -> IfName {
        self.name
    }

    fn io(&self, source: &std::io::Error) -> BusError {
        BusError::Io {
            name: self.name,
            errno: Errno::of(source),
        }
    }

    /// Sends one frame.
    pub fn send(&self, f: &CanFrame) -> Result<(), BusError> {
        let id = StandardId::new(f.id).expect("CanFrame ids are 11-bit");
        let frame =
            socketcan::CanFrame::new(id, f.bytes()).expect("CanFrame holds at most 8 bytes");
        self.socket.write_frame(&frame).map_err(|e| self.io(&e))
    }

    /// Sends an error frame of class `bits` (`ERROR_*`), as a controller reports a bus error.
    /// For tests and the virtual boards: on vcan the kernel delivers it like a real one.
    pub fn send_error(&self, bits: u32) -> Result<(), BusError> {
        let frame = socketcan::CanErrorFrame::new_error(bits, &[]).expect("no data");
        self.socket.write_frame(&frame).map_err(|e| self.io(&e))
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
            Err(source) => return Err(self.io(&source)),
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
        let Some(bus) = buses.iter().flatten().next() else {
            return Ok([false; 2]);
        };
        return Err(bus.io(&source));
    }
    Ok([fds[0].revents != 0, fds[1].revents != 0])
}
