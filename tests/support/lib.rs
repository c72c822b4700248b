//! Helpers for the end-to-end tests: the product's binaries, scratch directories, and the
//! recordings they write.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use hil_recording::Recording;

/// A binary of the workspace, from the target directory these tests were built into.
pub fn bin(name: &str) -> PathBuf {
    let exe = std::env::current_exe().expect("test executable path");
    // target/<profile>/deps/<test> → target/<profile>/<name>
    let dir = exe
        .parent()
        .and_then(Path::parent)
        .expect("target/<profile> directory");
    let path = dir.join(name);
    assert!(
        path.is_file(),
        "{} is missing: build the workspace's binaries first (scripts/test.sh does: cargo build --release --workspace --bins)",
        path.display()
    );
    path
}

/// A fresh scratch directory for one test.
pub fn scratch(test: &str) -> PathBuf {
    let dir = std::env::temp_dir()
        .join("hil-tests")
        .join(format!("{test}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).expect("create scratch dir");
    dir
}

/// A loop name no other test run uses at the same time.
pub fn loop_name(test: &str) -> String {
    format!("t{}-{test}", std::process::id())
}

pub fn hil(args: &[&str]) -> Output {
    let out = Command::new(bin("hil"))
        .args(args)
        .output()
        .expect("run hil");
    eprintln!(
        "$ hil {}\n{}{}",
        args.join(" "),
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    out
}

/// Runs `hil` and insists on success.
pub fn hil_ok(args: &[&str]) -> Output {
    let out = hil(args);
    assert!(
        out.status.success(),
        "hil {} failed: {:?}",
        args.join(" "),
        out.status
    );
    out
}

/// The clock master's tick that one look of `hil status` at loop `name` hears, if it hears
/// one. A look hears only the reports sent while it listens (it asks for no history), so the
/// tick is one the loop reached after this call began.
pub fn reported_tick(name: &str) -> Option<u64> {
    let out = Command::new(bin("hil"))
        .args(["status", "--loop", name, "--json"])
        .output()
        .expect("run hil status");
    serde_json::from_slice::<serde_json::Value>(&out.stdout)
        .ok()?
        .get("clock")?
        .get("ticks")?
        .as_u64()
}

/// Waits until `hil status` sees loop `name` past `tick` (a running loop, well started); returns
/// the tick it saw.
pub fn wait_for_tick(name: &str, tick: u64) -> u64 {
    let until = std::time::Instant::now() + std::time::Duration::from_secs(30);
    while std::time::Instant::now() < until {
        if let Some(t) = reported_tick(name).filter(|t| *t > tick) {
            return t;
        }
        std::thread::sleep(std::time::Duration::from_millis(100));
    }
    panic!("loop {name} did not reach tick {tick}");
}

pub fn recording(path: &Path) -> Recording {
    Recording::read(path).unwrap_or_else(|e| panic!("{e}"))
}

pub fn summary(dir: &Path) -> serde_json::Value {
    let text = std::fs::read(dir.join("summary.json")).expect("summary.json");
    serde_json::from_slice(&text).expect("summary is JSON")
}

/// A file of the repository (`docs/rigs/lab-axis.toml`).
pub fn repo_file(path: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("..").join(path)
}

/// The repository's test data.
pub fn data(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("data")
        .join(name)
}

/// A CSV of the test data as columns, by header name.
pub fn csv_columns(path: &Path) -> std::collections::BTreeMap<String, Vec<f64>> {
    let text = std::fs::read_to_string(path).expect("read csv");
    let mut lines = text.lines().filter(|l| !l.starts_with('#'));
    let header: Vec<String> = lines
        .next()
        .expect("header")
        .split(',')
        .map(str::to_string)
        .collect();
    let mut columns = vec![Vec::new(); header.len()];
    for line in lines {
        for (c, cell) in line.split(',').enumerate() {
            columns[c].push(cell.trim().parse::<f64>().expect("number"));
        }
    }
    header.into_iter().zip(columns).collect()
}

/// `100·‖a − b‖ / ‖a‖`, the benchmark's relative error.
pub fn relerr_pct(measured: &[f64], simulated: &[f64]) -> f64 {
    let n = measured.len().min(simulated.len());
    let num: f64 = (0..n).map(|i| (measured[i] - simulated[i]).powi(2)).sum();
    let den: f64 = measured[..n].iter().map(|x| x * x).sum();
    100.0 * (num / den).sqrt()
}

pub fn rms(a: &[f64], b: &[f64]) -> f64 {
    let n = a.len().min(b.len());
    ((0..n).map(|i| (a[i] - b[i]).powi(2)).sum::<f64>() / n as f64).sqrt()
}

/// Runs the independent Python reader on a recording; it prints per-channel counts and fails
/// on any missing or repeated tick.
pub fn python_check(mcap: &Path, expected_ticks: u64) -> String {
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("python/check_mcap.py");
    let out = Command::new("python3")
        .arg(&script)
        .arg(mcap)
        .arg(expected_ticks.to_string())
        .output()
        .expect("python3 is needed for the independent MCAP check (see tests/requirements.txt)");
    let text = format!(
        "{}{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    eprintln!("{text}");
    assert!(
        out.status.success(),
        "independent MCAP check failed:\n{text}"
    );
    text
}

/// The entities every EMPS-cascade recording shows in Rerun.
pub const EMPS_ENTITIES: [&str; 10] = [
    "reference/position_m",
    "sensor/position_m",
    "truth/true_position_m",
    "truth/true_velocity_m_s",
    "error/position_m",
    "command/vir_v",
    "command/nu_v",
    "command/velocity_est_m_s",
    "command/position_error_m",
    "reference/velocity_m_s",
];

/// Reads a Rerun file with Rerun's own tools (see `python/check_rrd.py`).
pub fn python_check_rrd(rrd: &Path, expected_ticks: u64, entities: &[&str]) -> String {
    check_rrd(rrd, expected_ticks, entities, false)
}

/// The same for a file that Rerun's own server saved from a live stream.
pub fn python_check_live_rrd(rrd: &Path, expected_ticks: u64, entities: &[&str]) -> String {
    check_rrd(rrd, expected_ticks, entities, true)
}

fn check_rrd(rrd: &Path, expected_ticks: u64, entities: &[&str], live: bool) -> String {
    let (complete, text) = read_rrd(rrd, expected_ticks, entities, live);
    assert!(
        complete,
        "Rerun's reader rejected {}:\n{text}",
        rrd.display()
    );
    text
}

/// Whether Rerun's reader finds every tick of `entities` in the file that Rerun's own server
/// saves from a live stream, and what it said.
pub fn live_rrd_complete(rrd: &Path, expected_ticks: u64, entities: &[&str]) -> (bool, String) {
    read_rrd(rrd, expected_ticks, entities, true)
}

fn read_rrd(rrd: &Path, expected_ticks: u64, entities: &[&str], live: bool) -> (bool, String) {
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("python/check_rrd.py");
    let out = Command::new("python3")
        .arg(&script)
        .arg(rrd)
        .arg(expected_ticks.to_string())
        .arg(entities.join(","))
        .args(live.then_some("--live"))
        .output()
        .expect("python3 with rerun-sdk is needed (see tests/requirements.txt)");
    let text = format!(
        "{}{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    eprintln!("{text}");
    (out.status.success(), text)
}

/// Where a drive emulator runs: in its own network namespace behind a veth pair when the
/// tests run as root and namespaces work (a real network path), else on loopback.
pub struct DriveHost {
    namespace: Option<String>,
    /// The address the emulator listens on and the bridge sends to.
    pub address: String,
    pub path: &'static str,
}

impl DriveHost {
    /// `slot` (1..=250) keeps the addresses of tests that run at once apart.
    pub fn new(slot: u8) -> DriveHost {
        let name = format!("hil{}s{slot}", std::process::id() % 100_000);
        if let Some(host) = Self::veth(&name, slot) {
            return host;
        }
        DriveHost {
            namespace: None,
            address: "127.0.0.1".into(),
            path: "loopback",
        }
    }

    fn veth(name: &str, slot: u8) -> Option<DriveHost> {
        // SAFETY: geteuid has no preconditions.
        if unsafe { geteuid() } != 0 {
            return None;
        }
        let ip = |args: &[&str]| {
            Command::new("ip")
                .args(args)
                .output()
                .is_ok_and(|o| o.status.success())
        };
        let (outer, inner) = (format!("{name}a"), format!("{name}b"));
        // The second octet from the pid keeps runs that overlap (or left a namespace behind)
        // on different subnets.
        let net = 100 + std::process::id() % 100;
        let (here, there) = (format!("10.{net}.{slot}.1"), format!("10.{net}.{slot}.2"));
        let ok = ip(&["netns", "add", name])
            && ip(&[
                "link", "add", &outer, "type", "veth", "peer", "name", &inner,
            ])
            && ip(&["link", "set", &inner, "netns", name])
            && ip(&["addr", "add", &format!("{here}/30"), "dev", &outer])
            && ip(&["link", "set", &outer, "up"])
            && ip(&[
                "netns",
                "exec",
                name,
                "ip",
                "addr",
                "add",
                &format!("{there}/30"),
                "dev",
                &inner,
            ])
            && ip(&["netns", "exec", name, "ip", "link", "set", &inner, "up"])
            && ip(&["netns", "exec", name, "ip", "link", "set", "lo", "up"]);
        let host = DriveHost {
            namespace: Some(name.to_string()),
            address: there,
            path: "veth pair into a network namespace",
        };
        if ok { Some(host) } else { None }
    }

    /// Starts `hil drive-emu --once --rig emps` with `args` on this host; returns it and its
    /// drive URL.
    pub fn emulator(&self, args: &[&str], report: &Path) -> (Emulator, String) {
        let mut with_rig = vec!["--rig", "emps"];
        with_rig.extend(args);
        self.emulator_of(&with_rig, report)
    }

    /// Starts `hil drive-emu --once` with `args` (which name its rig) on this host.
    pub fn emulator_of(&self, args: &[&str], report: &Path) -> (Emulator, String) {
        use std::io::BufRead;
        let mut command = match &self.namespace {
            Some(ns) => {
                let mut c = Command::new("ip");
                c.args(["netns", "exec", ns]).arg(bin("hil"));
                c
            }
            None => Command::new(bin("hil")),
        };
        let mut child = command
            .args(["drive-emu", "--once"])
            .arg("--listen")
            .arg(format!("udp://{}:0", self.address))
            .arg("--report")
            .arg(report)
            .args(args)
            .stderr(std::process::Stdio::piped())
            .spawn()
            .expect("start hil drive-emu");
        let stderr = child.stderr.take().expect("piped stderr");
        let mut lines = std::io::BufReader::new(stderr).lines();
        let first = lines
            .next()
            .and_then(Result::ok)
            .expect("the emulator says where it listens");
        let url = first
            .split_whitespace()
            .find(|w| w.starts_with("udp://"))
            .unwrap_or_else(|| panic!("no address in `{first}`"))
            .to_string();
        eprintln!("{first}");
        // The rest of its output goes on to the test's stderr.
        std::thread::spawn(move || {
            for line in lines.map_while(Result::ok) {
                eprintln!("{line}");
            }
        });
        (KilledOnDrop(child), url)
    }
}

/// A process a test started, killed if the test ends (or fails) before it exits by itself:
/// a child left running would hold the test's output pipe open.
pub struct KilledOnDrop(pub std::process::Child);

/// A running drive emulator.
pub type Emulator = KilledOnDrop;

impl KilledOnDrop {
    /// Waits up to `limit` for it to exit by itself.
    pub fn wait_for_exit(&mut self, limit: std::time::Duration) -> bool {
        let until = std::time::Instant::now() + limit;
        while std::time::Instant::now() < until {
            if matches!(self.0.try_wait(), Ok(Some(_))) {
                return true;
            }
            std::thread::sleep(std::time::Duration::from_millis(20));
        }
        false
    }
}

impl Drop for KilledOnDrop {
    fn drop(&mut self) {
        if matches!(self.0.try_wait(), Ok(None)) {
            let _ = self.0.kill();
            let _ = self.0.wait();
        }
    }
}

impl Drop for DriveHost {
    fn drop(&mut self) {
        if let Some(ns) = &self.namespace {
            // Deleting the namespace deletes the veth pair with it.
            let _ = Command::new("ip").args(["netns", "delete", ns]).status();
        }
    }
}

unsafe extern "C" {
    fn geteuid() -> u32;
}

/// The pid of a running `binary` whose command line also names `marker`.
pub fn find_process(binary: &str, marker: &str) -> Option<i32> {
    for entry in std::fs::read_dir("/proc").ok()?.flatten() {
        let Ok(pid) = entry.file_name().to_string_lossy().parse::<i32>() else {
            continue;
        };
        let Ok(cmdline) = std::fs::read(entry.path().join("cmdline")) else {
            continue;
        };
        let cmdline = String::from_utf8_lossy(&cmdline).into_owned();
        let program = cmdline.split('\0').next().unwrap_or_default();
        if program.rsplit('/').next() == Some(binary) && cmdline.contains(marker) {
            return Some(pid);
        }
    }
    None
}

/// An EtherCAT bus for the tests: a veth pair whose inner end lives in a network namespace,
/// where the emulated drive is the SubDevice; the bridge's MainDevice uses the outer end.
/// Needs root (raw sockets, namespaces); `None` without.
pub struct EthercatBus {
    namespace: String,
    /// The MainDevice's interface.
    pub interface: String,
    inner: String,
}

impl EthercatBus {
    /// `slot` keeps the interfaces of tests that run at once apart.
    pub fn new(slot: u8) -> Option<EthercatBus> {
        // SAFETY: geteuid has no preconditions.
        if unsafe { geteuid() } != 0 {
            return None;
        }
        let name = format!("hec{}s{slot}", std::process::id() % 100_000);
        let (outer, inner) = (format!("{name}a"), format!("{name}b"));
        let ip = |args: &[&str]| {
            Command::new("ip")
                .args(args)
                .output()
                .is_ok_and(|o| o.status.success())
        };
        let ok = ip(&["netns", "add", &name])
            && ip(&[
                "link", "add", &outer, "type", "veth", "peer", "name", &inner,
            ])
            && ip(&["link", "set", &inner, "netns", &name])
            && ip(&["link", "set", &outer, "up"])
            && ip(&["netns", "exec", &name, "ip", "link", "set", &inner, "up"]);
        let bus = EthercatBus {
            namespace: name,
            interface: outer,
            inner,
        };
        ok.then_some(bus)
    }

    pub fn url(&self) -> String {
        format!("ethercat://{}", self.interface)
    }

    /// Cuts the cable at the drive: its end of the pair goes down, and the MainDevice's end
    /// loses its carrier (frames sent there go nowhere), as an unplugged cable leaves a NIC.
    pub fn cut_cable(&self) -> bool {
        Command::new("ip")
            .args([
                "netns",
                "exec",
                &self.namespace,
                "ip",
                "link",
                "set",
                &self.inner,
                "down",
            ])
            .status()
            .is_ok_and(|s| s.success())
    }

    /// Starts `hil drive-emu --once --ethercat` with `args` (which may name its rig; emps
    /// otherwise) on the bus's inner end.
    pub fn emulator(&self, args: &[&str], report: &Path) -> Emulator {
        let mut command = Command::new("ip");
        command
            .args(["netns", "exec", &self.namespace])
            .arg(bin("hil"))
            .args(["drive-emu", "--once", "--ethercat", &self.inner])
            .arg("--report")
            .arg(report);
        if !args.iter().any(|a| *a == "--rig" || *a == "--config") {
            command.args(["--rig", "emps"]);
        }
        use std::io::BufRead;
        let mut child = command
            .args(args)
            .stderr(std::process::Stdio::piped())
            .spawn()
            .expect("start hil drive-emu --ethercat");
        // The SubDevice answers once its socket is open, which its first line says; the
        // bridge's scan retries nothing.
        let stderr = child.stderr.take().expect("piped stderr");
        let mut lines = std::io::BufReader::new(stderr).lines();
        let first = lines.next().and_then(Result::ok).unwrap_or_default();
        eprintln!("{first}");
        assert!(
            first.contains("as an EtherCAT servo on"),
            "the emulated drive did not start: {first}"
        );
        std::thread::spawn(move || {
            for line in lines.map_while(Result::ok) {
                eprintln!("{line}");
            }
        });
        KilledOnDrop(child)
    }
}

impl Drop for EthercatBus {
    fn drop(&mut self) {
        let _ = Command::new("ip")
            .args(["netns", "delete", &self.namespace])
            .status();
    }
}

/// Hosts for the multi-host tests (`scripts/hosts.sh`): `target` (10.77.0.1, and 10.77.1.1
/// towards the rogue), `desk` (10.77.0.2) and `rogue` (10.77.1.3), each its own network, IPC
/// and mount namespace with a private `/dev/shm`. Needs root; `None` without.
pub struct Hosts {
    tag: String,
}

impl Hosts {
    /// `slot` keeps the namespaces of tests that run at once apart.
    pub fn new(slot: u8) -> Option<Hosts> {
        // SAFETY: geteuid has no preconditions.
        if unsafe { geteuid() } != 0 {
            return None;
        }
        let tag = format!("mh{}s{slot}", std::process::id() % 100_000);
        let hosts = Hosts { tag };
        let _ = hosts.script(&["down"]);
        hosts.script(&["up"]).then_some(hosts)
    }

    fn script(&self, args: &[&str]) -> bool {
        Command::new(repo_file("scripts/hosts.sh"))
            .arg(args[0])
            .arg(&self.tag)
            .args(&args[1..])
            .env("HIL_HOSTS_DIR", self.dir())
            .output()
            .is_ok_and(|o| o.status.success())
    }

    fn dir(&self) -> PathBuf {
        std::env::temp_dir().join("hil-hosts")
    }

    /// `program` with `args` on `host`.
    pub fn command(&self, host: &str, program: &Path) -> Command {
        let mut command = Command::new(repo_file("scripts/hosts.sh"));
        command
            .args(["run", &self.tag, host])
            .arg(program)
            .env("HIL_HOSTS_DIR", self.dir());
        command
    }

    /// How many UDP sockets are open on `host` (its network namespace's `/proc/net/udp` and
    /// `udp6`, without their headers).
    pub fn udp_sockets(&self, host: &str) -> usize {
        let out = self
            .command(host, Path::new("cat"))
            .args(["/proc/net/udp", "/proc/net/udp6"])
            .output()
            .expect("read the host's UDP sockets");
        String::from_utf8_lossy(&out.stdout)
            .lines()
            .filter(|l| !l.trim_start().starts_with("sl "))
            .count()
    }

    /// Takes the target–desk link down or up.
    pub fn link(&self, up: bool) {
        assert!(self.script(&["link", if up { "up" } else { "down" }]));
    }
}

impl Drop for Hosts {
    fn drop(&mut self) {
        let _ = self.script(&["down"]);
    }
}
