//! Where a loop's processes run when it spans machines: `[hosts.<name>]` places processes on
//! hosts and says where each host's gateway is reached, `[gateway]` how the gateways talk.
//!
//! ```toml
//! [hosts.target]                    # the real-time target: the loop's clock
//! endpoint = "quic/10.77.0.1:7447"
//! runs = ["plant", "ctrl"]
//! certificate = "certs/target.pem"  # quic endpoints: this host's certificate and key
//! private_key = "certs/target.key"
//!
//! [hosts.desk]                      # a workstation: records, shows, schedules
//! endpoint = "quic/10.77.0.2:7447"
//! runs = ["logger", "viewer", "refgen"]
//! certificate = "certs/desk.pem"
//! private_key = "certs/desk.key"
//!
//! [gateway]
//! ca = "certs/ca.pem"               # the only authority whose certificates are let in
//! ```
//!
//! The host that runs the plant (or drive bridge) is the **hub**: every other host's gateway
//! connects to it and to nothing else, so every stream that crosses has the hub at one end.
//! A process a layout does not place runs on the hub. Where processes run is not part of what
//! the loop computes: a recording made across hosts is the one made on one host.

use std::collections::BTreeMap;
use std::net::SocketAddr;
use std::path::{Path, PathBuf};

use hil_contract::{HostName, Role, Stream};
use serde::{Deserialize, Serialize};

use crate::PlanError;

/// The processes a layout can place, by the names `runs` uses.
const PLACEABLE: [Role; 5] = [
    Role::Plant,
    Role::Controller,
    Role::ReferenceGenerator,
    Role::Logger,
    Role::Viewer,
];

/// How the gateways reach each other.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum LinkProtocol {
    /// Plain TCP: for a bench network that nothing else can reach.
    Tcp,
    /// QUIC: TLS 1.3 with mutual authentication, so only hosts with a certificate of the
    /// layout's CA can open a session. (Zenoh's `tls` link shares one TLS connection between
    /// its reader and writer, eclipse-zenoh/zenoh#2557, and broke within a second of a loop's
    /// two-way traffic here: it is refused.)
    Quic,
}

impl LinkProtocol {
    pub fn name(self) -> &'static str {
        match self {
            LinkProtocol::Tcp => "tcp",
            LinkProtocol::Quic => "quic",
        }
    }
}

/// A gateway's address: `tcp/IP:PORT` or `quic/IP:PORT` (Zenoh's locator syntax, restricted
/// to what a bench needs: no multicast, no scouting, one explicit address).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Endpoint {
    pub protocol: LinkProtocol,
    pub addr: SocketAddr,
}

impl Endpoint {
    pub fn parse(text: &str) -> Result<Endpoint, String> {
        let bad = || format!("endpoint `{text}`: expected tcp/IP:PORT or quic/IP:PORT");
        let (protocol, addr) = text.split_once('/').ok_or_else(bad)?;
        let protocol = match protocol {
            "tcp" => LinkProtocol::Tcp,
            "quic" => LinkProtocol::Quic,
            "tls" => {
                return Err(format!(
                    "endpoint `{text}`: use quic/ for authenticated links (Zenoh's tls link \
                     breaks under two-way traffic, eclipse-zenoh/zenoh#2557)"
                ));
            }
            _ => return Err(bad()),
        };
        let addr: SocketAddr = addr.parse().map_err(|_| bad())?;
        if addr.port() == 0 || addr.ip().is_unspecified() || addr.ip().is_multicast() {
            return Err(format!(
                "endpoint `{text}`: give the host's own address and a port (not 0, not a \
                 wildcard, not multicast): the other hosts connect to it"
            ));
        }
        Ok(Endpoint { protocol, addr })
    }
}

impl std::fmt::Display for Endpoint {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}/{}", self.protocol.name(), self.addr)
    }
}

/// A host's certificate and key for QUIC links.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct TlsIdentity {
    pub certificate: PathBuf,
    pub private_key: PathBuf,
}

#[derive(Debug, Clone, PartialEq)]
pub struct Host {
    pub name: HostName,
    pub endpoint: Endpoint,
    /// The processes placed here, in the file's order.
    pub runs: Vec<Role>,
    pub tls: Option<TlsIdentity>,
}

/// `[gateway]`: how the gateways talk.
#[derive(Debug, Clone, PartialEq)]
pub struct GatewaySettings {
    /// The certificate authority of the layout's hosts (QUIC only).
    pub ca: Option<PathBuf>,
    /// A link silent this long is lost: the bound on noticing a cable pulled or a host gone.
    pub lease_ms: u64,
    /// How long a gateway waits for the other hosts before the loop starts.
    pub attach_timeout_s: f64,
}

impl Default for GatewaySettings {
    fn default() -> Self {
        GatewaySettings {
            ca: None,
            lease_ms: 1000,
            attach_timeout_s: 120.0,
        }
    }
}

/// The hosts of a loop and what runs on each.
#[derive(Debug, Clone, PartialEq)]
pub struct HostLayout {
    hosts: Vec<Host>,
    hub: usize,
    pub gateway: GatewaySettings,
}

#[derive(Debug, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
struct HostEntry {
    endpoint: String,
    #[serde(default)]
    runs: Vec<String>,
    #[serde(skip_serializing_if = "Option::is_none")]
    certificate: Option<PathBuf>,
    #[serde(skip_serializing_if = "Option::is_none")]
    private_key: Option<PathBuf>,
}

#[derive(Debug, Default, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
struct GatewayEntry {
    #[serde(skip_serializing_if = "Option::is_none")]
    ca: Option<PathBuf>,
    #[serde(skip_serializing_if = "Option::is_none")]
    lease_ms: Option<u64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    attach_timeout_s: Option<f64>,
}

fn role_named(name: &str) -> Result<Role, String> {
    PLACEABLE
        .into_iter()
        .find(|r| r.node_name() == name)
        .ok_or_else(|| {
            format!(
                "no process `{name}` to place (one of {})",
                PLACEABLE.map(Role::node_name).join(", ")
            )
        })
}

/// A relative path in the file is relative to the working directory of the command that read
/// it; processes started later, from elsewhere, get it absolute.
fn absolute(path: &Path) -> PathBuf {
    if path.is_absolute() {
        return path.to_path_buf();
    }
    std::env::current_dir()
        .map(|dir| dir.join(path))
        .unwrap_or_else(|_| path.to_path_buf())
}

impl HostLayout {
    /// The layout of `[hosts]` and `[gateway]`; `None` when the loop runs on one host.
    pub fn from_tables(
        hosts: &toml::Table,
        gateway: &toml::Table,
    ) -> Result<Option<HostLayout>, PlanError> {
        if hosts.is_empty() {
            if !gateway.is_empty() {
                return Err(PlanError(
                    "[gateway] without [hosts.<name>]: a loop on one host has no gateway".into(),
                ));
            }
            return Ok(None);
        }
        let gateway: GatewayEntry = toml::Value::Table(gateway.clone())
            .try_into()
            .map_err(|e: toml::de::Error| PlanError(format!("[gateway] {}", e.message().trim())))?;
        let mut placed: BTreeMap<Role, HostName> = BTreeMap::new();
        let mut list = Vec::new();
        for (name, value) in hosts {
            let here = |m: String| PlanError(format!("[hosts.{name}] {m}"));
            let host_name = HostName::new(name).map_err(here)?;
            let entry: HostEntry = value
                .clone()
                .try_into()
                .map_err(|e: toml::de::Error| here(e.message().trim().to_string()))?;
            let endpoint = Endpoint::parse(&entry.endpoint).map_err(here)?;
            let mut runs = Vec::new();
            for process in &entry.runs {
                let role = role_named(process).map_err(here)?;
                if let Some(other) = placed.insert(role, host_name.clone()) {
                    return Err(here(format!("`{process}` is placed on host `{other}` too")));
                }
                runs.push(role);
            }
            let tls = match (endpoint.protocol, entry.certificate, entry.private_key) {
                (LinkProtocol::Quic, Some(certificate), Some(private_key)) => Some(TlsIdentity {
                    certificate: absolute(&certificate),
                    private_key: absolute(&private_key),
                }),
                (LinkProtocol::Quic, _, _) => {
                    return Err(here(
                        "a quic endpoint needs this host's `certificate` and `private_key`".into(),
                    ));
                }
                (LinkProtocol::Tcp, None, None) => None,
                (LinkProtocol::Tcp, _, _) => {
                    return Err(here(
                        "`certificate` and `private_key` are for quic endpoints; this one is tcp"
                            .into(),
                    ));
                }
            };
            list.push(Host {
                name: host_name,
                endpoint,
                runs,
                tls,
            });
        }
        let Some(hub) = list.iter().position(|h| h.runs.contains(&Role::Plant)) else {
            return Err(PlanError(
                "[hosts]: no host runs the plant; add \"plant\" to one host's `runs` (the \
                 drive bridge runs where the plant would)"
                    .into(),
            ));
        };
        let protocol = list[hub].endpoint.protocol;
        if let Some(other) = list.iter().find(|h| h.endpoint.protocol != protocol) {
            return Err(PlanError(format!(
                "[hosts.{}] endpoint {}: every host of a loop uses one protocol ({} here)",
                other.name,
                other.endpoint,
                protocol.name()
            )));
        }
        for (i, a) in list.iter().enumerate() {
            if let Some(b) = list[i + 1..].iter().find(|b| b.endpoint == a.endpoint) {
                return Err(PlanError(format!(
                    "[hosts.{}] and [hosts.{}] have one endpoint {}",
                    a.name, b.name, a.endpoint
                )));
            }
        }
        let defaults = GatewaySettings::default();
        let settings = GatewaySettings {
            ca: gateway.ca.as_deref().map(absolute),
            lease_ms: gateway.lease_ms.unwrap_or(defaults.lease_ms),
            attach_timeout_s: gateway
                .attach_timeout_s
                .unwrap_or(defaults.attach_timeout_s),
        };
        if protocol == LinkProtocol::Quic && settings.ca.is_none() {
            return Err(PlanError(
                "[gateway] quic endpoints need `ca`, the authority of the hosts' certificates"
                    .into(),
            ));
        }
        if !(100..=60_000).contains(&settings.lease_ms) {
            return Err(PlanError(format!(
                "[gateway] lease_ms {}: must be between 100 and 60000",
                settings.lease_ms
            )));
        }
        if !(settings.attach_timeout_s.is_finite() && settings.attach_timeout_s > 0.0) {
            return Err(PlanError(format!(
                "[gateway] attach_timeout_s {}: must be positive",
                settings.attach_timeout_s
            )));
        }
        Ok(Some(HostLayout {
            hosts: list,
            hub,
            gateway: settings,
        }))
    }

    /// The layout of a loop file's text (its `[hosts.*]` and `[gateway]` tables).
    pub fn from_text(text: &str) -> Result<Option<HostLayout>, PlanError> {
        let table: toml::Table = text
            .parse()
            .map_err(|e: toml::de::Error| PlanError(e.message().trim().to_string()))?;
        let section = |name: &str| {
            table
                .get(name)
                .and_then(|v| v.as_table())
                .cloned()
                .unwrap_or_default()
        };
        HostLayout::from_tables(&section("hosts"), &section("gateway"))
    }

    pub fn hosts(&self) -> &[Host] {
        &self.hosts
    }

    /// The host of the loop's clock, which every other host connects to.
    pub fn hub(&self) -> &Host {
        &self.hosts[self.hub]
    }

    pub fn host(&self, name: &str) -> Result<&Host, PlanError> {
        self.hosts
            .iter()
            .find(|h| h.name.as_str() == name)
            .ok_or_else(|| {
                PlanError(format!(
                    "no host `{name}` in [hosts] (it has {})",
                    self.names().join(", ")
                ))
            })
    }

    pub fn names(&self) -> Vec<&str> {
        self.hosts.iter().map(|h| h.name.as_str()).collect()
    }

    pub fn is_hub(&self, host: &Host) -> bool {
        host.name == self.hub().name
    }

    /// The host a process runs on: where the layout places it, else the hub.
    pub fn host_of(&self, role: Role) -> &Host {
        let role = if role == Role::DriveBridge {
            Role::Plant
        } else {
            role
        };
        self.hosts
            .iter()
            .find(|h| h.runs.contains(&role))
            .unwrap_or_else(|| self.hub())
    }

    /// Whether `role` runs on `host` (the hub also runs what the layout places nowhere).
    pub fn runs_on(&self, host: &Host, role: Role) -> bool {
        self.host_of(role).name == host.name
    }

    /// As TOML tables, for the file `hil up` hands its processes.
    pub fn to_toml(&self) -> String {
        let hosts: BTreeMap<String, HostEntry> = self
            .hosts
            .iter()
            .map(|h| {
                (
                    h.name.to_string(),
                    HostEntry {
                        endpoint: h.endpoint.to_string(),
                        runs: h.runs.iter().map(|r| r.node_name().to_string()).collect(),
                        certificate: h.tls.as_ref().map(|t| t.certificate.clone()),
                        private_key: h.tls.as_ref().map(|t| t.private_key.clone()),
                    },
                )
            })
            .collect();
        #[derive(Serialize)]
        struct Tables {
            hosts: BTreeMap<String, HostEntry>,
            gateway: GatewayEntry,
        }
        let tables = Tables {
            hosts,
            gateway: GatewayEntry {
                ca: self.gateway.ca.clone(),
                lease_ms: Some(self.gateway.lease_ms),
                attach_timeout_s: Some(self.gateway.attach_timeout_s),
            },
        };
        toml::to_string(&tables).unwrap_or_else(|e| format!("# cannot serialise: {e}"))
    }
}

/// Which streams cross between the hosts of a loop, given which streams each process
/// subscribes to (the plan's [`crate::Plan::subscriptions`]).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Crossings {
    /// Streams produced on this host that a process on another host subscribes to.
    pub exports: Vec<Stream>,
    /// Streams produced elsewhere that a process on this host subscribes to, with how many
    /// processes here subscribe (what this host's gateway waits for before it is ready).
    pub imports: Vec<(Stream, usize)>,
}

impl HostLayout {
    /// What crosses at `host`. `takes_part(role)` says whether a process runs at all (a
    /// logger or viewer bridge may not); `subscriptions(role)` what it subscribes to.
    pub fn crossings(
        &self,
        host: &Host,
        takes_part: &dyn Fn(Role) -> bool,
        subscriptions: &dyn Fn(Role) -> Vec<Stream>,
    ) -> Crossings {
        let consumers = |stream: Stream, here: bool| {
            PLACEABLE
                .into_iter()
                .filter(|&r| takes_part(r) && self.runs_on(host, r) == here)
                .filter(|&r| subscriptions(r).contains(&stream))
                .count()
        };
        let mut crossings = Crossings {
            exports: Vec::new(),
            imports: Vec::new(),
        };
        for stream in Stream::LOGGED {
            let produced_here = self.runs_on(host, stream.producer());
            if produced_here && consumers(stream, false) > 0 {
                crossings.exports.push(stream);
            }
            let here = consumers(stream, true);
            if !produced_here && here > 0 {
                crossings.imports.push((stream, here));
            }
        }
        crossings
    }

    /// A stream between two hosts neither of which is the hub: the gateways, which connect to
    /// the hub only, would not carry it.
    pub fn check_routes(
        &self,
        takes_part: &dyn Fn(Role) -> bool,
        subscriptions: &dyn Fn(Role) -> Vec<Stream>,
    ) -> Result<(), PlanError> {
        for stream in Stream::LOGGED {
            let from = self.host_of(stream.producer());
            if self.is_hub(from) {
                continue;
            }
            for role in PLACEABLE {
                let to = self.host_of(role);
                if takes_part(role)
                    && subscriptions(role).contains(&stream)
                    && to.name != from.name
                    && !self.is_hub(to)
                {
                    return Err(PlanError(format!(
                        "[hosts] the {stream} stream would cross from host `{}` to host `{}`, \
                         and only the plant's host `{}` is connected to every other: place {} \
                         on `{}` or on `{}`",
                        from.name,
                        to.name,
                        self.hub().name,
                        role.process(),
                        from.name,
                        self.hub().name
                    )));
                }
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn layout(text: &str) -> Result<Option<HostLayout>, PlanError> {
        HostLayout::from_text(text)
    }

    const TWO_HOSTS: &str = r#"
        [hosts.target]
        endpoint = "tcp/10.77.0.1:7447"
        runs = ["plant", "ctrl"]
        [hosts.desk]
        endpoint = "tcp/10.77.0.2:7447"
        runs = ["logger", "viewer", "refgen"]
    "#;

    /// The contract's subscriptions of a simulated loop in lockstep (no timing stream).
    fn subscriptions(role: Role) -> Vec<Stream> {
        [
            Stream::Reference,
            Stream::Sensor,
            Stream::Truth,
            Stream::Command,
        ]
        .into_iter()
        .filter(|s| role.subscribes(*s))
        .collect()
    }

    #[test]
    fn observers_on_the_desk_import_every_recorded_stream_and_export_the_reference() {
        let l = layout(TWO_HOSTS).unwrap().unwrap();
        assert_eq!(l.hub().name.as_str(), "target");
        let all = |_: Role| true;
        let desk = l.host("desk").unwrap();
        let at_desk = l.crossings(desk, &all, &subscriptions);
        assert_eq!(at_desk.exports, [Stream::Reference]);
        // sensor: refgen, logger, viewer; truth and command: logger, viewer.
        assert_eq!(
            at_desk.imports,
            [
                (Stream::Sensor, 3),
                (Stream::Truth, 2),
                (Stream::Command, 2)
            ]
        );
        let target = l.hub();
        let at_target = l.crossings(target, &all, &subscriptions);
        assert_eq!(
            at_target.exports,
            [Stream::Sensor, Stream::Truth, Stream::Command]
        );
        // reference: plant and controller.
        assert_eq!(at_target.imports, [(Stream::Reference, 2)]);
        // Without a viewer bridge, one consumer fewer of each imported stream at the desk.
        let no_viewer = |r: Role| r != Role::Viewer;
        assert_eq!(
            l.crossings(desk, &no_viewer, &subscriptions).imports,
            [
                (Stream::Sensor, 2),
                (Stream::Truth, 1),
                (Stream::Command, 1)
            ]
        );
        l.check_routes(&all, &subscriptions).unwrap();
    }

    #[test]
    fn a_remote_controller_imports_sensor_and_reference_and_exports_its_command() {
        let l = layout(
            r#"
            [hosts.target]
            endpoint = "tcp/10.77.0.1:7447"
            runs = ["plant"]
            [hosts.desk]
            endpoint = "tcp/10.77.0.2:7447"
            runs = ["ctrl"]
        "#,
        )
        .unwrap()
        .unwrap();
        let all = |_: Role| true;
        let desk = l.crossings(l.host("desk").unwrap(), &all, &subscriptions);
        assert_eq!(desk.exports, [Stream::Command]);
        assert_eq!(desk.imports, [(Stream::Reference, 1), (Stream::Sensor, 1)]);
        assert_eq!(l.host_of(Role::Logger).name.as_str(), "target");
        assert_eq!(l.host_of(Role::DriveBridge).name.as_str(), "target");
    }

    #[test]
    fn a_stream_between_two_hosts_that_are_not_the_hub_is_refused() {
        let l = layout(
            r#"
            [hosts.target]
            endpoint = "tcp/10.77.0.1:7447"
            runs = ["plant"]
            [hosts.desk]
            endpoint = "tcp/10.77.0.2:7447"
            runs = ["refgen"]
            [hosts.lab]
            endpoint = "tcp/10.77.0.3:7447"
            runs = ["ctrl"]
        "#,
        )
        .unwrap()
        .unwrap();
        let e = l.check_routes(&|_| true, &subscriptions).unwrap_err().0;
        assert!(
            e.contains("from host `desk` to host `lab`") && e.contains("hil-ctrl"),
            "{e}"
        );
    }

    #[test]
    fn bad_layouts_are_refused_naming_the_host_and_the_key() {
        for (text, wanted) in [
            (
                "[hosts.a]\nendpoint = \"tcp/10.0.0.1:7447\"\nruns = [\"ctrl\"]\n",
                "no host runs the plant",
            ),
            (
                "[hosts.a]\nendpoint = \"udp/10.0.0.1:7447\"\nruns = [\"plant\"]\n",
                "[hosts.a] endpoint `udp/10.0.0.1:7447`",
            ),
            (
                "[hosts.a]\nendpoint = \"tcp/0.0.0.0:7447\"\nruns = [\"plant\"]\n",
                "not a wildcard",
            ),
            (
                "[hosts.a]\nendpoint = \"tcp/10.0.0.1:7447\"\nruns = [\"plant\", \"gui\"]\n",
                "no process `gui`",
            ),
            (
                "[hosts.a]\nendpoint = \"tcp/10.0.0.1:7447\"\nruns = [\"plant\"]\n\
                 [hosts.b]\nendpoint = \"tcp/10.0.0.2:7447\"\nruns = [\"plant\"]\n",
                "placed on host `a` too",
            ),
            (
                "[hosts.a]\nendpoint = \"quic/10.0.0.1:7447\"\nruns = [\"plant\"]\n",
                "needs this host's `certificate`",
            ),
            (
                "[hosts.a]\nendpoint = \"quic/10.0.0.1:7447\"\nruns = [\"plant\"]\n\
                 certificate = \"a.pem\"\nprivate_key = \"a.key\"\n",
                "need `ca`",
            ),
            (
                "[hosts.a]\nendpoint = \"tcp/10.0.0.1:7447\"\nruns = [\"plant\"]\n\
                 [hosts.b]\nendpoint = \"quic/10.0.0.2:7447\"\n\
                 certificate = \"a.pem\"\nprivate_key = \"a.key\"\n",
                "one protocol",
            ),
            (
                "[hosts.a]\nendpoint = \"tcp/10.0.0.1:7447\"\nruns = [\"plant\"]\nport = 3\n",
                "unknown field `port`",
            ),
            (
                "[hosts.a]\nendpoint = \"tcp/10.0.0.1:7447\"\nruns = [\"plant\"]\n\
                 [gateway]\nlease_ms = 5\n",
                "lease_ms 5",
            ),
            ("[gateway]\nlease_ms = 500\n", "without [hosts.<name>]"),
            (
                "[hosts.a]\nendpoint = \"tls/10.0.0.1:7447\"\nruns = [\"plant\"]\n",
                "use quic/",
            ),
        ] {
            let e = layout(text).unwrap_err().0;
            assert!(e.contains(wanted), "{text}: {e}");
            assert!(!e.contains('\n'), "{e}");
        }
        assert_eq!(layout("").unwrap(), None);
    }

    #[test]
    fn the_layout_survives_the_file_hil_up_hands_its_processes() {
        let l = layout(TWO_HOSTS).unwrap().unwrap();
        let again = layout(&l.to_toml()).unwrap().unwrap();
        assert_eq!(again, l);
    }
}
