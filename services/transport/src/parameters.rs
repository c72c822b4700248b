//! The ports of the parameter services (`hil/<loop>/parameter_requests`, `hil/<loop>/parameters`):
//! events beside the per-tick streams, whose samples are the contract's.

use std::time::Duration;

use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::prelude::*;

use hil_contract::parameters::{ParameterChange, ParameterRequest};

use crate::error::IpcError;
use crate::node::LoopNode;

const REQUESTS: &str = "parameter_requests";
const CHANGES: &str = "parameters";
/// Changes are rare; a consumer drains them every millisecond or so.
const BUFFER: usize = 64;
/// A consumer that has not drained 64 changes in this long is not draining.
const STALL: Duration = Duration::from_millis(500);

pub type RequestPublisher = Publisher<ipc::Service, ParameterRequest, ()>;
pub type RequestSubscriber = Subscriber<ipc::Service, ParameterRequest, ()>;
pub type ChangePublisher = Publisher<ipc::Service, ParameterChange, ()>;
pub type ChangeSubscriber = Subscriber<ipc::Service, ParameterChange, ()>;

fn port_err(what: &str, e: impl std::fmt::Debug) -> IpcError {
    IpcError::Service {
        service: what.to_string(),
        detail: format!("{e:?}"),
    }
}

impl LoopNode {
    fn parameter_service<T: std::fmt::Debug + ZeroCopySend + 'static>(
        &self,
        stream: &str,
        lossy: bool,
    ) -> Result<
        iceoryx2::service::port_factory::publish_subscribe::PortFactory<ipc::Service, T, ()>,
        IpcError,
    > {
        let service = format!("hil/{}/{stream}", self.loop_name());
        let name: ServiceName = service
            .as_str()
            .try_into()
            .map_err(|e| port_err(&service, e))?;
        self.iceoryx_node()
            .service_builder(&name)
            .publish_subscribe::<T>()
            .enable_safe_overflow(lossy)
            .subscriber_max_buffer_size(BUFFER)
            // Changes are retained for a logger that takes a dead one's place.
            .history_size(if lossy { 0 } else { BUFFER })
            .max_publishers(8)
            .max_subscribers(8)
            .open_or_create()
            .map_err(|e| port_err(&service, e))
    }

    /// `hil set`'s side: requests out.
    pub fn parameter_requests_out(&self) -> Result<RequestPublisher, IpcError> {
        // A request nobody drains (the controller is gone) is dropped, not waited on: the
        // requester sees no answer and says so.
        self.parameter_service::<ParameterRequest>(REQUESTS, true)?
            .publisher_builder()
            .create()
            .map_err(|e| port_err(REQUESTS, e))
    }

    /// The controller's side: requests in.
    pub fn parameter_requests_in(&self) -> Result<RequestSubscriber, IpcError> {
        self.parameter_service::<ParameterRequest>(REQUESTS, true)?
            .subscriber_builder()
            .create()
            .map_err(|e| port_err(REQUESTS, e))
    }

    /// The controller's side: every change out. The recorder must not miss one, so a full
    /// consumer is waited for (briefly: changes are rare), never overwritten.
    pub fn parameter_changes_out(&self) -> Result<ChangePublisher, IpcError> {
        self.parameter_service::<ParameterChange>(CHANGES, false)?
            .publisher_builder()
            .backpressure_strategy(BackpressureStrategy::RetryUntilDelivered)
            .set_backpressure_handler(|info: &iceoryx2::port::BackpressureInfo| {
                if info.elapsed_time > STALL {
                    iceoryx2::port::BackpressureAction::DiscardDataAndFail
                } else {
                    std::thread::yield_now();
                    iceoryx2::port::BackpressureAction::Retry
                }
            })
            .create()
            .map_err(|e| port_err(CHANGES, e))
    }

    /// The recorders' and `hil set`'s side: changes in, from now on.
    pub fn parameter_changes_in(&self) -> Result<ChangeSubscriber, IpcError> {
        self.parameter_service::<ParameterChange>(CHANGES, false)?
            .subscriber_builder()
            .history_request(0)
            .create()
            .map_err(|e| port_err(CHANGES, e))
    }

    /// A logger in a dead one's place: the last changes the controller made, then every new one.
    pub fn parameter_changes_in_resumed(&self) -> Result<ChangeSubscriber, IpcError> {
        self.parameter_service::<ParameterChange>(CHANGES, false)?
            .subscriber_builder()
            .history_request(BUFFER)
            .create()
            .map_err(|e| port_err(CHANGES, e))
    }
}

/// Sends one event sample.
pub fn send<T: std::fmt::Debug + Copy + ZeroCopySend>(
    publisher: &Publisher<ipc::Service, T, ()>,
    value: T,
) -> Result<(), IpcError> {
    let sample = publisher
        .loan_uninit()
        .map_err(|e| port_err("parameters", e))?;
    sample
        .write_payload(value)
        .send()
        .map_err(|e| port_err("parameters", e))?;
    Ok(())
}

/// The next event sample waiting, if any.
pub fn receive<T: std::fmt::Debug + Copy + ZeroCopySend>(
    subscriber: &Subscriber<ipc::Service, T, ()>,
) -> Result<Option<T>, IpcError> {
    match subscriber.receive() {
        Ok(Some(sample)) => Ok(Some(*sample)),
        Ok(None) => Ok(None),
        Err(e) => Err(port_err("parameters", e)),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use hil_contract::parameters::{ChangeSource, NEXT_TICK, Text};

    #[test]
    fn a_change_goes_from_the_controller_to_every_consumer() {
        let name = format!("params-unit-{}", std::process::id());
        let ctrl = LoopNode::join(&name, hil_contract::Role::Controller).unwrap();
        let logger = LoopNode::join(&name, hil_contract::Role::Logger).unwrap();
        let requests_in = ctrl.parameter_requests_in().unwrap();
        let changes_out = ctrl.parameter_changes_out().unwrap();
        let requests_out = logger.parameter_requests_out().unwrap();
        let changes_in = logger.parameter_changes_in().unwrap();
        let request = ParameterRequest {
            id: 7,
            at_tick: NEXT_TICK,
            value: 150.0,
            name: Text::new("ctrl.kp_1_s"),
            unit: Text::new("1/s"),
        };
        send(&requests_out, request).unwrap();
        let got = receive(&requests_in).unwrap().expect("the request arrived");
        assert_eq!(got, request);
        let change = ParameterChange {
            request: got.id,
            tick: 12,
            old: 160.18,
            new: got.value,
            applied: 1,
            name: got.name,
            unit: got.unit,
            refusal: Text::default(),
        };
        send(&changes_out, change).unwrap();
        let seen = receive(&changes_in).unwrap().expect("the change arrived");
        assert_eq!(seen, change);
        assert_eq!(seen.source(), ChangeSource::Request(7));
        assert!(receive(&changes_in).unwrap().is_none());
    }
}
