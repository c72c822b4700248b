//! Ping-pong between two processes: the round trip of one sample and its echo, over iceoryx2
//! (busy-poll, event wake-up, the product's spin-then-block) and over sockets (Unix datagram,
//! blocking and polling; Unix stream, blocking; UDP loopback, blocking). The echo side is
//! `hil bench-peer`, a second process started by the measuring one.
//!
//! Up to 1 KiB a message is one fixed-size sample; above, it is a waveform block
//! ([`hil_transport::waveform`]) that each side writes in place in shared memory and only
//! stamps with its sequence number, as a producer of a block writes it once where it lies. A
//! socket copies the whole block into the kernel and out again in each direction; datagram
//! sockets do not carry 64 KiB at all, so large blocks go over the Unix stream socket.

use std::io::{Read, Write};
use std::net::UdpSocket;
use std::os::unix::net::{UnixDatagram, UnixListener, UnixStream};
use std::path::{Path, PathBuf};
use std::time::Duration;

use anyhow::{Context, bail};
use hil_contract::waveform::WaveformHeader;
use hil_runtime::stats::Distribution;
use hil_transport::clock::now_ns;
use hil_transport::stop::StopFlag;
use hil_transport::waveform::{self, WaveformPublisher};
use hil_transport::{IpcError, WaitPolicy, Waited, iceoryx_config, quiet_iceoryx_logs, wait_for};
use iceoryx2::port::listener::Listener;
use iceoryx2::port::notifier::Notifier;
use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::prelude::*;

#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum Transport {
    /// iceoryx2, both sides busy-poll.
    Iceoryx2Poll,
    /// iceoryx2, both sides block on an event after every send.
    Iceoryx2Event,
    /// iceoryx2 with the product's wait strategy (spin, then block on the event).
    Iceoryx2Hil,
    /// Unix datagram socket, blocking receive.
    UdsBlock,
    /// Unix datagram socket, non-blocking receive in a busy loop.
    UdsPoll,
    /// UDP on the loopback interface, blocking receive.
    UdpBlock,
    /// Unix stream socket, blocking receive: carries blocks of any size.
    UdsStream,
}

impl Transport {
    pub const ALL: [Transport; 7] = [
        Transport::Iceoryx2Poll,
        Transport::Iceoryx2Event,
        Transport::Iceoryx2Hil,
        Transport::UdsBlock,
        Transport::UdsPoll,
        Transport::UdpBlock,
        Transport::UdsStream,
    ];

    /// Whether one message of `size` bytes fits the transport (datagrams stop short of 64 KiB
    /// with the kernel's default buffers).
    pub fn carries(self, size: usize) -> bool {
        match self {
            Transport::UdsBlock | Transport::UdsPoll | Transport::UdpBlock => size <= 1024,
            _ => true,
        }
    }

    pub fn name(self) -> &'static str {
        match self {
            Transport::Iceoryx2Poll => "iceoryx2_poll",
            Transport::Iceoryx2Event => "iceoryx2_event",
            Transport::Iceoryx2Hil => "iceoryx2_hil",
            Transport::UdsBlock => "uds_block",
            Transport::UdsPoll => "uds_poll",
            Transport::UdpBlock => "udp_block",
            Transport::UdsStream => "uds_stream",
        }
    }

    fn arg(self) -> &'static str {
        match self {
            Transport::Iceoryx2Poll => "iceoryx2-poll",
            Transport::Iceoryx2Event => "iceoryx2-event",
            Transport::Iceoryx2Hil => "iceoryx2-hil",
            Transport::UdsBlock => "uds-block",
            Transport::UdsPoll => "uds-poll",
            Transport::UdpBlock => "udp-block",
            Transport::UdsStream => "uds-stream",
        }
    }
}

/// Sample payloads of the sizes measured: a sequence number and filler.
#[derive(Debug, Clone, Copy, ZeroCopySend)]
#[repr(C)]
#[type_name("hil.bench.Payload64")]
pub struct Payload64 {
    seq: u64,
    fill: [u8; 56],
}

#[derive(Debug, Clone, Copy, ZeroCopySend)]
#[repr(C)]
#[type_name("hil.bench.Payload1024")]
pub struct Payload1024 {
    seq: u64,
    fill: [u8; 1016],
}

pub trait Payload: std::fmt::Debug + Copy + ZeroCopySend + 'static {
    fn with_seq(seq: u64) -> Self;
    fn seq(&self) -> u64;
}

impl Payload for Payload64 {
    fn with_seq(seq: u64) -> Self {
        Payload64 { seq, fill: [7; 56] }
    }
    fn seq(&self) -> u64 {
        self.seq
    }
}

impl Payload for Payload1024 {
    fn with_seq(seq: u64) -> Self {
        Payload1024 {
            seq,
            fill: [7; 1016],
        }
    }
    fn seq(&self) -> u64 {
        self.seq
    }
}

/// What the ping-pong loop needs of one side's iceoryx2 ports, whatever the message.
trait IoxPorts {
    fn send(&self, seq: u64, notify: bool) -> anyhow::Result<()>;
    fn poll(&self) -> Result<Option<u64>, IpcError>;
    fn listener(&self) -> &Listener<ipc::Service>;
    /// Whether the other side subscribes to what this one sends.
    fn peer_attached(&self) -> bool;
}

fn iox_error(e: &dyn std::fmt::Debug) -> anyhow::Error {
    anyhow::anyhow!("iceoryx2: {e:?}")
}

fn iox_node() -> anyhow::Result<Node<ipc::Service>> {
    quiet_iceoryx_logs();
    hil_transport::private_root().map_err(anyhow::Error::msg)?;
    NodeBuilder::new()
        .config(&iceoryx_config())
        .signal_handling_mode(SignalHandlingMode::Disabled)
        .create::<ipc::Service>()
        .map_err(|x| iox_error(&x))
}

fn bench_service(name: &str, topic: &str) -> anyhow::Result<ServiceName> {
    format!("hilbench/{name}/{topic}")
        .as_str()
        .try_into()
        .map_err(|x| iox_error(&x))
}

type EventService = iceoryx2::service::port_factory::event::PortFactory<ipc::Service>;

fn event_service(
    node: &Node<ipc::Service>,
    name: &str,
    topic: &str,
) -> anyhow::Result<EventService> {
    node.service_builder(&bench_service(name, topic)?)
        .event()
        .open_or_create()
        .map_err(|x| iox_error(&x))
}

/// One side's wake-up ports, whatever the message: it notifies the other side's listener after
/// a send, and blocks on its own.
struct Wake {
    notifier: Notifier<ipc::Service>,
    listener: Listener<ipc::Service>,
}

impl Wake {
    fn open(
        node: &Node<ipc::Service>,
        name: &str,
        send: &str,
        receive: &str,
    ) -> anyhow::Result<Wake> {
        Ok(Wake {
            notifier: event_service(node, name, send)?
                .notifier_builder()
                .create()
                .map_err(|x| iox_error(&x))?,
            listener: event_service(node, name, receive)?
                .listener_builder()
                .create()
                .map_err(|x| iox_error(&x))?,
        })
    }

    fn sent(&self, notify: bool) -> anyhow::Result<()> {
        if notify {
            self.notifier.notify().map_err(|e| iox_error(&e))?;
        }
        Ok(())
    }
}

/// One side's ports of a ping-pong of fixed-size samples.
struct IoxSide<P: Payload> {
    publisher: Publisher<ipc::Service, P, ()>,
    subscriber: Subscriber<ipc::Service, P, ()>,
    wake: Wake,
    _node: Node<ipc::Service>,
    outgoing: iceoryx2::service::port_factory::publish_subscribe::PortFactory<ipc::Service, P, ()>,
}

fn iox_side<P: Payload>(name: &str, send: &str, receive: &str) -> anyhow::Result<IoxSide<P>> {
    let node = iox_node()?;
    let open = |topic: &str| -> anyhow::Result<_> {
        node.service_builder(&bench_service(name, topic)?)
            .publish_subscribe::<P>()
            .subscriber_max_buffer_size(4)
            .open_or_create()
            .map_err(|x| iox_error(&x))
    };
    let incoming = open(receive)?;
    let outgoing = open(send)?;
    Ok(IoxSide {
        subscriber: incoming
            .subscriber_builder()
            .create()
            .map_err(|x| iox_error(&x))?,
        // Listening before publishing, so that the peer sees this side ready to be woken.
        wake: Wake::open(&node, name, send, receive)?,
        publisher: outgoing
            .publisher_builder()
            .create()
            .map_err(|x| iox_error(&x))?,
        outgoing,
        _node: node,
    })
}

impl<P: Payload> IoxPorts for IoxSide<P> {
    fn send(&self, seq: u64, notify: bool) -> anyhow::Result<()> {
        let slot = self.publisher.loan_uninit().map_err(|e| iox_error(&e))?;
        slot.write_payload(P::with_seq(seq))
            .send()
            .map_err(|e| iox_error(&e))?;
        self.wake.sent(notify)
    }

    fn poll(&self) -> Result<Option<u64>, IpcError> {
        self.subscriber
            .receive()
            .map(|s| s.map(|s| s.payload().seq()))
            .map_err(|e| IpcError::Listener(format!("{e:?}")))
    }

    fn listener(&self) -> &Listener<ipc::Service> {
        &self.wake.listener
    }

    fn peer_attached(&self) -> bool {
        self.outgoing.dynamic_config().number_of_subscribers() > 0
    }
}

/// One side's ports of a ping-pong of waveform blocks: each side stamps its block's header
/// and leaves the values where they lie.
struct WaveSide {
    publisher: WaveformPublisher,
    subscriber: Subscriber<ipc::Service, [f64], WaveformHeader>,
    wake: Wake,
    outgoing: waveform::WaveformService,
    values: u32,
    _node: Node<ipc::Service>,
}

fn wave_side(name: &str, send: &str, receive: &str, bytes: usize) -> anyhow::Result<WaveSide> {
    let node = iox_node()?;
    let values = bytes / std::mem::size_of::<f64>();
    let topic = |t: &str| format!("hilbench/{name}/{t}");
    let incoming = waveform::open(&node, &topic(receive), 4)?;
    let outgoing = waveform::open(&node, &topic(send), 4)?;
    Ok(WaveSide {
        publisher: waveform::publisher(&outgoing, values)?,
        subscriber: incoming
            .subscriber_builder()
            .create()
            .map_err(|x| iox_error(&x))?,
        wake: Wake::open(&node, name, send, receive)?,
        outgoing,
        values: u32::try_from(values).context("block too large")?,
        _node: node,
    })
}

impl IoxPorts for WaveSide {
    fn send(&self, seq: u64, notify: bool) -> anyhow::Result<()> {
        let block = waveform::loan(
            &self.publisher,
            WaveformHeader {
                tick: seq,
                time_ns: 0,
                channels: 1,
                samples_per_channel: self.values,
            },
        )?;
        block.send().map_err(|e| iox_error(&e))?;
        self.wake.sent(notify)
    }

    fn poll(&self) -> Result<Option<u64>, IpcError> {
        self.subscriber
            .receive()
            .map(|s| s.map(|s| s.user_header().tick))
            .map_err(|e| IpcError::Listener(format!("{e:?}")))
    }

    fn listener(&self) -> &Listener<ipc::Service> {
        &self.wake.listener
    }

    fn peer_attached(&self) -> bool {
        self.outgoing.dynamic_config().number_of_subscribers() > 0
    }
}

/// The next sequence number from the other side, waited for as `transport` waits.
fn iox_receive(side: &dyn IoxPorts, transport: Transport) -> anyhow::Result<u64> {
    let never = StopFlag::never();
    let policy = match transport {
        Transport::Iceoryx2Poll => WaitPolicy {
            hot_spin: Duration::from_secs(3600),
            spin: Duration::from_secs(3600),
            ..WaitPolicy::default()
        },
        Transport::Iceoryx2Event => WaitPolicy {
            hot_spin: Duration::ZERO,
            spin: Duration::ZERO,
            ..WaitPolicy::default()
        },
        _ => WaitPolicy::default(),
    };
    match wait_for(&policy, None, &never, Some(side.listener()), || side.poll())? {
        Waited::Got(seq) => Ok(seq),
        _ => bail!("the echo process went silent"),
    }
}

/// Opens this side's ports for messages of `size` bytes: fixed samples up to 1 KiB, waveform
/// blocks above.
fn iox_ports(
    name: &str,
    send: &str,
    receive: &str,
    size: usize,
) -> anyhow::Result<Box<dyn IoxPorts>> {
    Ok(match size {
        0..=64 => Box::new(iox_side::<Payload64>(name, send, receive)?),
        65..=1024 => Box::new(iox_side::<Payload1024>(name, send, receive)?),
        _ => Box::new(wave_side(name, send, receive, size)?),
    })
}
fn uds_path(name: &str, side: &str) -> PathBuf {
    std::env::temp_dir().join(format!("hilbench-{name}-{side}.sock"))
}

/// The measuring side: `rounds` round trips after a tenth as many for warm-up.
pub fn ping(
    transport: Transport,
    size: usize,
    rounds: u64,
    peer: &dyn Fn(&[String]) -> anyhow::Result<std::process::Child>,
) -> anyhow::Result<Distribution> {
    let name = format!("{}-{}-{}", transport.arg(), size, std::process::id());
    let warmup = (rounds / 10).max(100);
    let args = |extra: &[&str]| -> Vec<String> {
        let mut a = vec![
            "bench-peer".to_string(),
            "--transport".into(),
            transport.arg().into(),
            "--size".into(),
            size.to_string(),
            "--name".into(),
            name.clone(),
            "--rounds".into(),
            (rounds + warmup).to_string(),
        ];
        a.extend(extra.iter().map(|s| s.to_string()));
        a
    };
    let mut rtt = Distribution::default();
    let mut measure = |i: u64, t0: u64| {
        if i >= warmup {
            rtt.record(now_ns() - t0);
        }
    };
    let mut child;
    match transport {
        Transport::Iceoryx2Poll | Transport::Iceoryx2Event | Transport::Iceoryx2Hil => {
            let side = iox_ports(&name, "ping", "pong", size)?;
            child = peer(&args(&[]))?;
            // The echo side is ready when it subscribes to our pings.
            let start = std::time::Instant::now();
            while !side.peer_attached() {
                if start.elapsed() > Duration::from_secs(10) {
                    bail!("the echo process did not attach");
                }
                std::thread::sleep(Duration::from_millis(1));
            }
            let notify = transport != Transport::Iceoryx2Poll;
            for i in 0..rounds + warmup {
                let t0 = now_ns();
                side.send(i, notify)?;
                let seq = iox_receive(side.as_ref(), transport)?;
                if seq != i {
                    bail!("echo {seq} for ping {i}");
                }
                measure(i, t0);
            }
        }
        Transport::UdsStream => {
            let mine = uds_path(&name, "ping");
            let _ = std::fs::remove_file(&mine);
            let listener = UnixListener::bind(&mine).context("binding the ping socket")?;
            child = peer(&args(&["--peer", &mine.display().to_string()]))?;
            let (mut stream, _) = listener.accept().context("waiting for the echo process")?;
            stream.set_read_timeout(Some(Duration::from_secs(10)))?;
            let mut buf = vec![0u8; size.max(8)];
            for i in 0..rounds + warmup {
                let t0 = now_ns();
                buf[..8].copy_from_slice(&i.to_le_bytes());
                stream.write_all(&buf[..size.max(8)])?;
                stream.read_exact(&mut buf[..size.max(8)])?;
                measure(i, t0);
            }
            let _ = std::fs::remove_file(&mine);
        }
        Transport::UdsBlock | Transport::UdsPoll => {
            let mine = uds_path(&name, "ping");
            let _ = std::fs::remove_file(&mine);
            let socket = UnixDatagram::bind(&mine).context("binding the ping socket")?;
            child = peer(&args(&["--peer", &mine.display().to_string()]))?;
            let mut buf = vec![0u8; size.max(8)];
            socket.set_read_timeout(Some(Duration::from_secs(10)))?;
            let (_, from) = socket
                .recv_from(&mut buf)
                .context("waiting for the echo's hello")?;
            let echo = from
                .as_pathname()
                .context("echo socket has no path")?
                .to_path_buf();
            socket.connect(&echo)?;
            if transport == Transport::UdsPoll {
                socket.set_nonblocking(true)?;
            }
            for i in 0..rounds + warmup {
                let t0 = now_ns();
                buf[..8].copy_from_slice(&i.to_le_bytes());
                socket.send(&buf[..size])?;
                loop {
                    match socket.recv(&mut buf) {
                        Ok(_) => break,
                        Err(e) if e.kind() == std::io::ErrorKind::WouldBlock => {
                            std::hint::spin_loop()
                        }
                        Err(e) => return Err(e.into()),
                    }
                }
                measure(i, t0);
            }
            let _ = std::fs::remove_file(&mine);
        }
        Transport::UdpBlock => {
            let socket = UdpSocket::bind("127.0.0.1:0")?;
            let mine = socket.local_addr()?;
            child = peer(&args(&["--peer", &mine.to_string()]))?;
            let mut buf = vec![0u8; size.max(8)];
            socket.set_read_timeout(Some(Duration::from_secs(10)))?;
            let (_, from) = socket
                .recv_from(&mut buf)
                .context("waiting for the echo's hello")?;
            socket.connect(from)?;
            for i in 0..rounds + warmup {
                let t0 = now_ns();
                buf[..8].copy_from_slice(&i.to_le_bytes());
                socket.send(&buf[..size])?;
                socket.recv(&mut buf)?;
                measure(i, t0);
            }
        }
    }
    let status = child.wait()?;
    if !status.success() {
        bail!("the echo process failed: {status}");
    }
    Ok(rtt)
}

/// The echo side (`hil bench-peer`).
pub fn echo(
    transport: Transport,
    size: usize,
    name: &str,
    rounds: u64,
    peer: Option<&str>,
) -> anyhow::Result<()> {
    match transport {
        Transport::Iceoryx2Poll | Transport::Iceoryx2Event | Transport::Iceoryx2Hil => {
            let side = iox_ports(name, "pong", "ping", size)?;
            let notify = transport != Transport::Iceoryx2Poll;
            for _ in 0..rounds {
                let seq = iox_receive(side.as_ref(), transport)?;
                side.send(seq, notify)?;
            }
            Ok(())
        }
        Transport::UdsStream => {
            let mut stream = UnixStream::connect(peer.context("--peer is required")?)?;
            let mut buf = vec![0u8; size.max(8)];
            for _ in 0..rounds {
                stream.read_exact(&mut buf)?;
                stream.write_all(&buf)?;
            }
            Ok(())
        }
        Transport::UdsBlock | Transport::UdsPoll => {
            let target = Path::new(peer.context("--peer is required")?);
            let mine = uds_path(name, "echo");
            let _ = std::fs::remove_file(&mine);
            let socket = UnixDatagram::bind(&mine)?;
            socket.connect(target)?;
            let mut buf = vec![0u8; size.max(8)];
            socket.send(b"hello")?;
            if transport == Transport::UdsPoll {
                socket.set_nonblocking(true)?;
            }
            for _ in 0..rounds {
                let n = loop {
                    match socket.recv(&mut buf) {
                        Ok(n) => break n,
                        Err(e) if e.kind() == std::io::ErrorKind::WouldBlock => {
                            std::hint::spin_loop()
                        }
                        Err(e) => return Err(e.into()),
                    }
                };
                socket.send(&buf[..n])?;
            }
            let _ = std::fs::remove_file(&mine);
            Ok(())
        }
        Transport::UdpBlock => {
            // Any local address: the measuring side may be across a veth pair.
            let socket = UdpSocket::bind("0.0.0.0:0")?;
            socket.connect(peer.context("--peer is required")?)?;
            socket.send(b"hello")?;
            let mut buf = vec![0u8; size.max(8)];
            for _ in 0..rounds {
                let n = socket.recv(&mut buf)?;
                socket.send(&buf[..n])?;
            }
            Ok(())
        }
    }
}
