//! A raw `AF_PACKET` socket for EtherCAT frames on one interface (needs CAP_NET_RAW). Bound
//! to EtherType 0x88A4, it does not see the frames it sends itself, so a SubDevice on one end
//! of a veth pair hears only its MainDevice.

use std::ffi::CString;
use std::io;
use std::os::fd::{AsFd, AsRawFd, FromRawFd, OwnedFd};

use hil_transport::clock::{now_ns, wait_readable};

use crate::wire::ETHERTYPE;

/// What ended a [`RawSocket::recv_or_wake`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Woken {
    Frame(usize),
    Wake,
    Timeout,
}

/// An eventfd: what another thread signals to end a wait.
pub struct WakeFd(OwnedFd);

impl WakeFd {
    pub fn new() -> io::Result<WakeFd> {
        // SAFETY: plain eventfd(2) call; the result is checked.
        let fd = unsafe { libc::eventfd(0, libc::EFD_NONBLOCK | libc::EFD_CLOEXEC) };
        if fd < 0 {
            return Err(io::Error::last_os_error());
        }
        // SAFETY: `fd` is a fresh descriptor this function owns.
        Ok(WakeFd(unsafe { OwnedFd::from_raw_fd(fd) }))
    }

    pub fn signal(&self) {
        let one = 1u64.to_ne_bytes();
        // SAFETY: writes 8 bytes from a buffer of 8 bytes to an eventfd.
        unsafe { libc::write(self.0.as_raw_fd(), one.as_ptr().cast(), 8) };
    }

    pub fn fd(&self) -> std::os::fd::BorrowedFd<'_> {
        use std::os::fd::AsFd;
        self.0.as_fd()
    }
}

pub struct RawSocket {
    fd: OwnedFd,
    interface: String,
}

impl RawSocket {
    pub fn open(interface: &str) -> io::Result<RawSocket> {
        let name = CString::new(interface)
            .map_err(|_| io::Error::new(io::ErrorKind::InvalidInput, "interface name has a NUL"))?;
        // SAFETY: a valid NUL-terminated name.
        let index = unsafe { libc::if_nametoindex(name.as_ptr()) };
        if index == 0 {
            return Err(io::Error::new(
                io::ErrorKind::NotFound,
                format!("no network interface `{interface}`"),
            ));
        }
        let protocol = ETHERTYPE.to_be();
        // SAFETY: plain socket(2) call; the result is checked.
        let raw = unsafe {
            libc::socket(
                libc::AF_PACKET,
                libc::SOCK_RAW | libc::SOCK_NONBLOCK | libc::SOCK_CLOEXEC,
                i32::from(protocol),
            )
        };
        if raw < 0 {
            let e = io::Error::last_os_error();
            return Err(io::Error::new(
                e.kind(),
                format!("raw socket on {interface} (needs CAP_NET_RAW): {e}"),
            ));
        }
        // SAFETY: `raw` is a fresh descriptor this function owns.
        let fd = unsafe { OwnedFd::from_raw_fd(raw) };
        // SAFETY: zeroed sockaddr_ll is a valid starting value.
        let mut addr: libc::sockaddr_ll = unsafe { std::mem::zeroed() };
        addr.sll_family = libc::AF_PACKET as u16;
        addr.sll_protocol = protocol;
        addr.sll_ifindex = index as i32;
        // SAFETY: `addr` is a valid sockaddr_ll of the size given.
        let r = unsafe {
            libc::bind(
                fd.as_raw_fd(),
                (&addr as *const libc::sockaddr_ll).cast(),
                std::mem::size_of::<libc::sockaddr_ll>() as u32,
            )
        };
        if r < 0 {
            return Err(io::Error::last_os_error());
        }
        Ok(RawSocket {
            fd,
            interface: interface.to_string(),
        })
    }

    pub fn interface(&self) -> &str {
        &self.interface
    }

    /// Waits until a frame is there or `wake` (an eventfd) is signalled, until `deadline_ns`;
    /// takes the frame or the wake-up.
    pub fn recv_or_wake(
        &self,
        buf: &mut [u8],
        wake: std::os::fd::BorrowedFd<'_>,
        deadline_ns: u64,
    ) -> io::Result<Woken> {
        if let Some(n) = self.recv(buf, None)? {
            return Ok(Woken::Frame(n));
        }
        let [_, woken] = wait_readable([self.fd.as_fd(), wake], deadline_ns)?;
        if woken {
            let mut count = [0u8; 8];
            // SAFETY: reads the 8-byte counter of an eventfd into a buffer of 8 bytes.
            unsafe { libc::read(wake.as_raw_fd(), count.as_mut_ptr().cast(), 8) };
            return Ok(Woken::Wake);
        }
        match self.recv(buf, None)? {
            Some(n) => Ok(Woken::Frame(n)),
            None => Ok(Woken::Timeout),
        }
    }

    pub fn send(&self, frame: &[u8]) -> io::Result<()> {
        // SAFETY: a valid buffer of the length given.
        let n = unsafe { libc::send(self.fd.as_raw_fd(), frame.as_ptr().cast(), frame.len(), 0) };
        if n < 0 {
            return Err(io::Error::last_os_error());
        }
        Ok(())
    }

    /// One frame into `buf`, waiting until `deadline_ns` on the monotonic clock (`None`: only
    /// what is there).
    pub fn recv(&self, buf: &mut [u8], deadline_ns: Option<u64>) -> io::Result<Option<usize>> {
        loop {
            // SAFETY: a valid, writable buffer of the length given.
            let n =
                unsafe { libc::recv(self.fd.as_raw_fd(), buf.as_mut_ptr().cast(), buf.len(), 0) };
            if n >= 0 {
                return Ok(Some(n as usize));
            }
            let e = io::Error::last_os_error();
            if !matches!(
                e.kind(),
                io::ErrorKind::WouldBlock | io::ErrorKind::Interrupted
            ) {
                return Err(e);
            }
            let Some(deadline) = deadline_ns else {
                return Ok(None);
            };
            if now_ns() >= deadline {
                return Ok(None);
            }
            wait_readable([self.fd.as_fd()], deadline)?;
        }
    }
}
