//! How frames reach a drive. The bridge and the emulator see a [`Transport`]: send one frame,
//! receive one frame until a deadline. UDP is the link of this build; an EtherCAT or CAN link
//! is another implementation of the same trait beside it.

use std::io;
use std::net::{SocketAddr, ToSocketAddrs, UdpSocket};

use hil_transport::clock::{now_ns, wait_readable};

use crate::frame::FRAME_BYTES;

/// Where a drive is: `udp://HOST:PORT` (this project's drive link) or `ethercat://IFACE` (an
/// EtherCAT bus on a network interface, the bridge its MainDevice).
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum DriveUrl {
    Udp(SocketAddr),
    Ethercat { interface: String },
}

#[derive(Debug, thiserror::Error)]
#[error("drive address `{url}`: {reason}")]
pub struct UrlError {
    pub url: String,
    pub reason: String,
}

/// Linux interface names: at most 15 bytes, no slash, no whitespace.
fn valid_interface(name: &str) -> bool {
    !name.is_empty()
        && name.len() <= 15
        && name
            .bytes()
            .all(|b| b.is_ascii_graphic() && b != b'/' && b != b':')
}

impl DriveUrl {
    /// The address a UDP drive listens on; port 0 lets the system choose one.
    pub fn parse_listen(url: &str) -> Result<DriveUrl, UrlError> {
        Self::parse_with(url, true)
    }

    pub fn parse(url: &str) -> Result<DriveUrl, UrlError> {
        Self::parse_with(url, false)
    }

    fn parse_with(url: &str, any_port: bool) -> Result<DriveUrl, UrlError> {
        let bad = |reason: &str| UrlError {
            url: url.to_string(),
            reason: reason.to_string(),
        };
        let (scheme, rest) = url
            .split_once("://")
            .ok_or_else(|| bad("expected udp://HOST:PORT or ethercat://IFACE"))?;
        match scheme {
            "udp" => {}
            "ethercat" if any_port => {
                return Err(bad(
                    "a UDP drive listens on udp://HOST:PORT; an EtherCAT drive takes --ethercat IFACE",
                ));
            }
            "ethercat" => {
                if !valid_interface(rest) {
                    return Err(bad(&format!("`{rest}` is not a network interface name")));
                }
                return Ok(DriveUrl::Ethercat {
                    interface: rest.to_string(),
                });
            }
            _ => {
                return Err(bad(&format!(
                    "link `{scheme}` is not built in; this build has udp and ethercat"
                )));
            }
        }
        let addr = rest
            .to_socket_addrs()
            .map_err(|e| bad(&format!("cannot resolve `{rest}`: {e}")))?
            .next()
            .ok_or_else(|| bad("resolves to no address"))?;
        if addr.port() == 0 && !any_port {
            return Err(bad("port 0 is not a drive's port"));
        }
        Ok(DriveUrl::Udp(addr))
    }
}

impl std::fmt::Display for DriveUrl {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            DriveUrl::Udp(addr) => write!(f, "udp://{addr}"),
            DriveUrl::Ethercat { interface } => write!(f, "ethercat://{interface}"),
        }
    }
}

/// A datagram link carrying whole frames.
pub trait Transport: Send {
    /// Sends one frame to the peer.
    fn send(&mut self, frame: &[u8; FRAME_BYTES]) -> io::Result<()>;
    /// Waits until a datagram arrives or the monotonic clock passes `deadline_ns`
    /// (`None`: return at once if nothing is there). Returns its length in `buf`.
    fn recv(&mut self, buf: &mut [u8], deadline_ns: Option<u64>) -> io::Result<Option<usize>>;
    /// What the link is, for summaries and messages.
    fn describe(&self) -> String;
}

/// The bridge's end: talks to one drive address.
pub struct UdpClient {
    socket: UdpSocket,
    peer: SocketAddr,
}

impl UdpClient {
    pub fn connect(addr: SocketAddr) -> io::Result<UdpClient> {
        let local: SocketAddr = if addr.is_ipv4() {
            "0.0.0.0:0".parse().expect("literal address")
        } else {
            "[::]:0".parse().expect("literal address")
        };
        let socket = UdpSocket::bind(local)?;
        // connect() makes the kernel drop datagrams from anyone but the drive.
        socket.connect(addr)?;
        socket.set_nonblocking(true)?;
        Ok(UdpClient { socket, peer: addr })
    }
}

/// The drive's end: answers whoever configured it last.
pub struct UdpServer {
    socket: UdpSocket,
    peer: Option<SocketAddr>,
}

impl UdpServer {
    pub fn bind(addr: SocketAddr) -> io::Result<UdpServer> {
        let socket = UdpSocket::bind(addr)?;
        socket.set_nonblocking(true)?;
        Ok(UdpServer { socket, peer: None })
    }

    pub fn local_addr(&self) -> io::Result<SocketAddr> {
        self.socket.local_addr()
    }

    /// Frames go to this peer from now on (the master that sent the last Configure).
    pub fn answer_to(&mut self, peer: SocketAddr) {
        self.peer = Some(peer);
    }

    /// Receives one datagram and says who sent it.
    pub fn recv_from(
        &mut self,
        buf: &mut [u8],
        deadline_ns: Option<u64>,
    ) -> io::Result<Option<(usize, SocketAddr)>> {
        recv_until(&self.socket, deadline_ns, |s| s.recv_from(buf))
    }
}

/// Receives one datagram from a non-blocking socket, waiting until `deadline_ns` (`None`:
/// only what is there).
fn recv_until<T>(
    socket: &UdpSocket,
    deadline_ns: Option<u64>,
    mut recv: impl FnMut(&UdpSocket) -> io::Result<T>,
) -> io::Result<Option<T>> {
    use std::os::fd::AsFd;
    loop {
        match recv(socket) {
            Ok(v) => return Ok(Some(v)),
            Err(e) if is_timeout(&e) || e.kind() == io::ErrorKind::ConnectionRefused => {}
            Err(e) => return Err(e),
        }
        let Some(deadline) = deadline_ns else {
            return Ok(None);
        };
        if now_ns() >= deadline {
            return Ok(None);
        }
        wait_readable([socket.as_fd()], deadline)?;
    }
}

fn is_lost_send(e: &io::Error) -> bool {
    matches!(
        e.kind(),
        io::ErrorKind::ConnectionRefused | io::ErrorKind::WouldBlock
    )
}

fn is_timeout(e: &io::Error) -> bool {
    matches!(
        e.kind(),
        io::ErrorKind::WouldBlock | io::ErrorKind::TimedOut | io::ErrorKind::Interrupted
    )
}

impl Transport for UdpClient {
    fn send(&mut self, frame: &[u8; FRAME_BYTES]) -> io::Result<()> {
        match self.socket.send(frame) {
            Ok(_) => Ok(()),
            // A drive that is not up yet answers with ICMP port unreachable, and a full send
            // buffer refuses the frame: it is lost like any other, and the peer's sequence
            // check, the retries and the watchdog deal with it.
            Err(e) if is_lost_send(&e) => Ok(()),
            Err(e) => Err(e),
        }
    }

    fn recv(&mut self, buf: &mut [u8], deadline_ns: Option<u64>) -> io::Result<Option<usize>> {
        recv_until(&self.socket, deadline_ns, |s| s.recv(buf))
    }

    fn describe(&self) -> String {
        format!("udp://{}", self.peer)
    }
}

impl Transport for UdpServer {
    fn send(&mut self, frame: &[u8; FRAME_BYTES]) -> io::Result<()> {
        match self.peer {
            Some(peer) => match self.socket.send_to(frame, peer) {
                Ok(_) => Ok(()),
                Err(e) if is_lost_send(&e) => Ok(()),
                Err(e) => Err(e),
            },
            None => Ok(()),
        }
    }

    fn recv(&mut self, buf: &mut [u8], deadline_ns: Option<u64>) -> io::Result<Option<usize>> {
        Ok(self.recv_from(buf, deadline_ns)?.map(|(n, _)| n))
    }

    fn describe(&self) -> String {
        match self.socket.local_addr() {
            Ok(a) => format!("udp://{a}"),
            Err(_) => "udp".to_string(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn urls_name_what_is_wrong() {
        assert!(DriveUrl::parse("udp://127.0.0.1:7700").is_ok());
        assert_eq!(
            DriveUrl::parse("ethercat://veth-ecat0").unwrap(),
            DriveUrl::Ethercat {
                interface: "veth-ecat0".into()
            }
        );
        for (url, says) in [
            ("127.0.0.1:7700", "expected udp://"),
            ("ethercat://", "not a network interface"),
            ("ethercat://a/b", "not a network interface"),
            ("ethercat://much-too-long-name", "not a network interface"),
            ("can://can0", "not built in"),
            ("udp://127.0.0.1:0", "port 0"),
            ("udp://no-such-host.invalid:7700", "cannot resolve"),
            ("udp://127.0.0.1", "cannot resolve"),
        ] {
            let e = DriveUrl::parse(url).unwrap_err().to_string();
            assert!(e.contains(says) && e.contains(url), "{url}: {e}");
        }
    }

    #[test]
    fn a_frame_crosses_a_real_socket_and_a_deadline_ends_a_wait() {
        let mut server = UdpServer::bind("127.0.0.1:0".parse().unwrap()).unwrap();
        let url = DriveUrl::parse(&format!("udp://{}", server.local_addr().unwrap())).unwrap();
        let DriveUrl::Udp(addr) = url else {
            panic!("{url} is not udp")
        };
        let mut client = UdpClient::connect(addr).unwrap();
        let frame = [7u8; FRAME_BYTES];
        client.send(&frame).unwrap();
        let mut buf = [0u8; 512];
        let (n, from) = server
            .recv_from(&mut buf, Some(now_ns() + 1_000_000_000))
            .unwrap()
            .unwrap();
        assert_eq!(&buf[..n], &frame[..]);
        server.answer_to(from);
        server.send(&frame).unwrap();
        assert_eq!(
            client
                .recv(&mut buf, Some(now_ns() + 1_000_000_000))
                .unwrap(),
            Some(FRAME_BYTES)
        );
        let t0 = now_ns();
        assert_eq!(client.recv(&mut buf, Some(t0 + 20_000_000)).unwrap(), None);
        assert!(now_ns() - t0 >= 15_000_000);
        assert_eq!(client.recv(&mut buf, None).unwrap(), None);
    }
}
