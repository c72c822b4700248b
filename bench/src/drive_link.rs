//! The drive's link across a real network path, side by side in one run: a veth pair into a
//! network namespace (root only), a UDP echo (`udp_veth`, a drive-link frame's 204 bytes)
//! against one EtherCAT process data exchange with the emulated drive (`ethercat_veth`, an
//! LRW of the loop's mapping and the AL state check, served by the emulated SubDevice).
//! Neither side runs at real-time priority, so that the two compare like for like.

use std::net::UdpSocket;
use std::process::{Command, Stdio};
use std::time::Duration;

use anyhow::{Context, bail};
use hil_ethercat::maindevice::{Bus, BusOptions, Carrier, Outputs};
use hil_runtime::stats::Distribution;
use hil_transport::clock::now_ns;

/// A veth pair whose inner end is in its own namespace; deleted with it.
pub(super) struct VethPair {
    namespace: String,
    outer: String,
    inner: String,
    pub(super) here: String,
    pub(super) there: String,
}

impl VethPair {
    pub(super) fn new() -> anyhow::Result<VethPair> {
        let id = std::process::id() % 100_000;
        let namespace = format!("hilb{id}");
        let (outer, inner) = (format!("hilb{id}a"), format!("hilb{id}b"));
        let net = 100 + id % 100;
        let (here, there) = (format!("10.{net}.251.1"), format!("10.{net}.251.2"));
        let pair = VethPair {
            namespace,
            outer,
            inner,
            here,
            there,
        };
        let ns = pair.namespace.clone();
        let steps: [Vec<&str>; 6] = [
            vec!["netns", "add", &ns],
            vec![
                "link",
                "add",
                &pair.outer,
                "type",
                "veth",
                "peer",
                "name",
                &pair.inner,
            ],
            vec!["link", "set", &pair.inner, "netns", &ns],
            vec!["link", "set", &pair.outer, "up"],
            vec!["netns", "exec", &ns, "ip", "link", "set", &pair.inner, "up"],
            vec!["netns", "exec", &ns, "ip", "link", "set", "lo", "up"],
        ];
        for step in steps {
            ip(&step)?;
        }
        let here_cidr = format!("{}/30", pair.here);
        let there_cidr = format!("{}/30", pair.there);
        ip(&["addr", "add", &here_cidr, "dev", &pair.outer])?;
        ip(&[
            "netns",
            "exec",
            &ns,
            "ip",
            "addr",
            "add",
            &there_cidr,
            "dev",
            &pair.inner,
        ])?;
        Ok(pair)
    }

    /// `exe` with `args` inside the namespace.
    fn spawn(&self, exe: &std::path::Path, args: &[String]) -> anyhow::Result<std::process::Child> {
        Command::new("ip")
            .args(["netns", "exec", &self.namespace])
            .arg(exe)
            .args(args)
            .stdin(Stdio::null())
            .stderr(Stdio::null())
            .spawn()
            .context("starting a process in the namespace")
    }
}

impl VethPair {
    /// `hil` with `args` inside the namespace as another host: its own IPC namespace, its own
    /// `/dev/shm` and `TMPDIR`, so that nothing reaches this side but through the network.
    pub(super) fn spawn_host(
        &self,
        args: &[String],
        tmp: &std::path::Path,
    ) -> anyhow::Result<std::process::Child> {
        let exe = super::hil_exe()?;
        std::fs::create_dir_all(tmp)?;
        Command::new("ip")
            .args(["netns", "exec", &self.namespace])
            .args([
                "unshare",
                "--ipc",
                "--mount",
                "--propagation",
                "private",
                "sh",
                "-c",
            ])
            .arg(r#"mount -t tmpfs -o mode=1777 hil-shm /dev/shm && TMPDIR="$0" exec "$@""#)
            .arg(tmp)
            .arg(exe)
            .args(args)
            .stdin(Stdio::null())
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn()
            .context("starting a host in the namespace")
    }
}

impl Drop for VethPair {
    fn drop(&mut self) {
        let _ = Command::new("ip")
            .args(["netns", "delete", &self.namespace])
            .status();
    }
}

fn ip(args: &[&str]) -> anyhow::Result<()> {
    let out = Command::new("ip")
        .args(args)
        .output()
        .context("running ip")?;
    if !out.status.success() {
        bail!(
            "ip {}: {}",
            args.join(" "),
            String::from_utf8_lossy(&out.stderr).trim()
        );
    }
    Ok(())
}

/// Whether this machine can build the pair (root).
pub fn available() -> bool {
    // SAFETY: geteuid has no preconditions.
    unsafe { libc::geteuid() == 0 }
}

/// Round trips of `rounds` exchanges over each link; `(name, payload bytes, distribution)`.
pub fn measure(rounds: u64) -> anyhow::Result<Vec<(&'static str, usize, Distribution)>> {
    let pair = VethPair::new()?;
    let warmup = (rounds / 10).max(100);
    let udp = udp(&pair, rounds, warmup).context("UDP over the veth pair")?;
    let ethercat = ethercat(&pair, rounds, warmup).context("EtherCAT over the veth pair")?;
    Ok(vec![udp, ethercat])
}

fn udp(
    pair: &VethPair,
    rounds: u64,
    warmup: u64,
) -> anyhow::Result<(&'static str, usize, Distribution)> {
    let rtt = udp_round_trips(pair, hil_drive_link::FRAME_BYTES, rounds, warmup)?;
    Ok(("udp_veth", hil_drive_link::FRAME_BYTES, rtt))
}

/// Round trips of `size`-byte datagrams to an echo on the pair's other side (blocking sockets).
pub(super) fn udp_round_trips(
    pair: &VethPair,
    size: usize,
    rounds: u64,
    warmup: u64,
) -> anyhow::Result<Distribution> {
    let socket = UdpSocket::bind(format!("{}:0", pair.here))?;
    let mine = socket.local_addr()?;
    let args: Vec<String> = [
        "bench-peer",
        "--transport",
        "udp-block",
        "--size",
        &size.to_string(),
        "--name",
        "veth",
        "--rounds",
        &(rounds + warmup).to_string(),
        "--peer",
        &mine.to_string(),
    ]
    .iter()
    .map(|s| s.to_string())
    .collect();
    let mut child = pair.spawn(&super::peer_exe()?, &args)?;
    socket.set_read_timeout(Some(Duration::from_secs(10)))?;
    let mut buf = [0u8; 2048];
    let (_, from) = socket
        .recv_from(&mut buf)
        .context("waiting for the echo's hello")?;
    socket.connect(from)?;
    let mut rtt = Distribution::default();
    for i in 0..rounds + warmup {
        let t0 = now_ns();
        buf[..8].copy_from_slice(&i.to_le_bytes());
        socket.send(&buf[..size])?;
        socket.recv(&mut buf)?;
        if i >= warmup {
            rtt.record(now_ns() - t0);
        }
    }
    if !child.wait()?.success() {
        bail!("the UDP echo failed");
    }
    Ok(rtt)
}

fn ethercat(
    pair: &VethPair,
    rounds: u64,
    warmup: u64,
) -> anyhow::Result<(&'static str, usize, Distribution)> {
    let args: Vec<String> = [
        "drive-emu",
        "--once",
        "--rig",
        "emps",
        "--fifo-priority",
        "0",
        "--ethercat",
        &pair.inner,
    ]
    .iter()
    .map(|s| s.to_string())
    .collect();
    let mut child = pair.spawn(&super::hil_exe()?, &args)?;
    std::thread::sleep(Duration::from_millis(300));
    let rig = hil_rig::RigConfig::Emps(Default::default());
    let signals = rig.signals();
    let names = |s: &[hil_rig::Signal]| s.iter().map(|s| s.name.clone()).collect::<Vec<_>>();
    let (sensor_names, input_names) = (names(&signals.sensor), names(&signals.inputs));
    let carriers = |names: &[String], what| {
        hil_ethercat::servo::carriers(&rig, &[], names, what).map_err(anyhow::Error::msg)
    };
    let (sensors, inputs) = (
        carriers(&sensor_names, "sensor signal")?,
        carriers(&input_names, "input")?,
    );
    let mut bus = Bus::open(&BusOptions {
        interface: pair.outer.clone(),
        sensors: sensors.clone(),
        inputs: inputs.clone(),
        sensor_names: sensor_names.clone(),
        input_names,
        cycle_ns: 1_000_000,
        pdu_timeout: Duration::from_millis(100),
        state_timeout: Duration::from_secs(5),
        fifo_priority: None,
        dc: false,
        rig: "emps".into(),
        mode: hil_drive_link::OperatingMode::Cst,
        esi: None,
    })?;
    let command = vec![0.0; inputs.len()];
    let mut values = vec![0.0; sensors.len()];
    // No drive cycle runs (the drive is never enabled): the link and the SubDevice only.
    let outputs = Outputs {
        controlword: 0,
        inputs: &command,
    };
    let mut rtt = Distribution::default();
    for i in 0..rounds + warmup {
        let t0 = now_ns();
        if bus.exchange(&outputs, &mut values)?.is_none() {
            bail!("exchange {i} was lost on an undisturbed link");
        }
        if i >= warmup {
            rtt.record(now_ns() - t0);
        }
    }
    bus.close()?;
    let _ = child.wait();
    // Ethernet 14 + EtherCAT 2 + LRW (10 + image + 2) + FPRD AL status and code (10 + 6 + 2).
    let objects = |c: &[Carrier]| c.iter().map(|c| c.object).collect::<Vec<_>>();
    let (rx, tx) = hil_ethercat::servo::mapping(&objects(&sensors), &objects(&inputs));
    let image = hil_ethercat::od::image_bytes(&rx) + hil_ethercat::od::image_bytes(&tx);
    Ok(("ethercat_veth", 14 + 2 + 12 + image + 18, rtt))
}
