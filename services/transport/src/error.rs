use hil_contract::{CONTRACT_VERSION, FrameError, Stream};

#[derive(Debug, thiserror::Error)]
pub enum IpcError {
    #[error("cannot create iceoryx2 node `{role}`: {detail}")]
    Node { role: String, detail: String },
    #[error(
        "service {service} was created by a peer built from another sample contract \
         (this build speaks v{CONTRACT_VERSION}); rebuild every process of the loop from one version"
    )]
    IncompatibleContract { service: String },
    #[error("service {service}: {detail}")]
    Service { service: String, detail: String },
    #[error("{stream} port: {detail}")]
    Port { stream: Stream, detail: String },
    #[error("event listener: {0}")]
    Listener(String),
    #[error("waveform stream: {0}")]
    Waveform(String),
    #[error(transparent)]
    Frame(#[from] FrameError),
    #[error(
        "no {stream} sample for tick {tick} within {waited_s:.1} s; is the {producer} running?"
    )]
    PeerSilent {
        stream: Stream,
        tick: u64,
        waited_s: f64,
        producer: &'static str,
    },
    #[error(
        "the {peer} process (pid {pid}) of loop `{loop_name}` died while this one waited for \
         {stream} tick {tick}"
    )]
    PeerDied {
        loop_name: String,
        peer: String,
        pid: i64,
        stream: Stream,
        tick: u64,
    },
    #[error(
        "the {producer} left loop `{loop_name}` without ending the {stream} stream while this \
         process waited for tick {tick}"
    )]
    PeerLeft {
        loop_name: String,
        producer: &'static str,
        stream: Stream,
        tick: u64,
    },
    #[error("stopped by signal")]
    Stopped,
    #[error("the {role} process may not subscribe to the {stream} stream")]
    NotSubscriber { role: &'static str, stream: Stream },
}
