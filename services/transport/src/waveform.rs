//! Waveforms: a block of samples per message (an oversampled phase current within one tick, a
//! scope capture, a batch of encoder edges), carried zero-copy whatever its size. The producer
//! writes the values straight into the loaned shared memory and the consumer reads them where
//! they lie: the transport's cost does not grow with the block, where a socket copies it twice.
//!
//! A waveform stream is `[f64]` slices under a [`WaveformHeader`]; the slice is at most the
//! `max_values` the service was opened with.

use iceoryx2::port::publisher::Publisher;
use iceoryx2::prelude::*;
use iceoryx2::sample_mut::SampleMut;
use iceoryx2::service::port_factory::publish_subscribe::PortFactory;

use hil_contract::waveform::WaveformHeader;

use crate::error::IpcError;

pub type WaveformService = PortFactory<ipc::Service, [f64], WaveformHeader>;
pub type WaveformPublisher = Publisher<ipc::Service, [f64], WaveformHeader>;

/// Opens (or creates) a waveform stream whose subscribers hold up to `buffer` blocks.
pub fn open(
    node: &Node<ipc::Service>,
    service: &str,
    buffer: usize,
) -> Result<WaveformService, IpcError> {
    let err = |detail: String| IpcError::Service {
        service: service.to_string(),
        detail,
    };
    let name: ServiceName = service.try_into().map_err(|e| err(format!("{e:?}")))?;
    node.service_builder(&name)
        .publish_subscribe::<[f64]>()
        .user_header::<WaveformHeader>()
        .subscriber_max_buffer_size(buffer)
        .open_or_create()
        .map_err(|e| err(format!("{e:?}")))
}

/// A publisher of blocks of up to `max_values` values.
pub fn publisher(
    service: &WaveformService,
    max_values: usize,
) -> Result<WaveformPublisher, IpcError> {
    service
        .publisher_builder()
        .initial_max_slice_len(max_values)
        .create()
        .map_err(|e| IpcError::Waveform(format!("cannot create a publisher: {e:?}")))
}

/// Loans a block of `header.len()` values for the producer to write in place. The values are
/// what the slot held last (zeros at first): a producer writes every value it sends.
pub fn loan(
    publisher: &WaveformPublisher,
    header: WaveformHeader,
) -> Result<SampleMut<ipc::Service, [f64], WaveformHeader>, IpcError> {
    let mut slot = publisher.loan_slice_uninit(header.len()).map_err(|e| {
        IpcError::Waveform(format!(
            "cannot loan a block of {} values: {e:?}",
            header.len()
        ))
    })?;
    *slot.user_header_mut() = header;
    // SAFETY: the slice lies in a shared-memory segment that the kernel handed out zero-filled
    // and that only ever holds f64 values written by earlier blocks, so every byte is
    // initialised, and every bit pattern is a valid f64. Writing all values first would cost a
    // pass over the block, which is the copy this stream exists to avoid.
    Ok(unsafe { slot.assume_init() })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_block_arrives_whole_with_its_header_in_another_port() {
        crate::quiet_iceoryx_logs();
        crate::private_root().unwrap();
        let node = NodeBuilder::new()
            .config(&crate::iceoryx_config())
            .signal_handling_mode(SignalHandlingMode::Disabled)
            .create::<ipc::Service>()
            .unwrap();
        let service = open(
            &node,
            &format!("hil-test/waveform/{}", std::process::id()),
            4,
        )
        .unwrap();
        let subscriber = service.subscriber_builder().create().unwrap();
        let publisher = publisher(&service, 1 << 17).unwrap();
        let header = WaveformHeader {
            tick: 42,
            time_ns: 42_000_000,
            channels: 3,
            samples_per_channel: 20,
        };
        let mut block = loan(&publisher, header).unwrap();
        for (i, v) in block.payload_mut().iter_mut().enumerate() {
            *v = i as f64 * 0.5;
        }
        block.send().unwrap();
        let got = subscriber.receive().unwrap().expect("the block");
        assert_eq!(*got.user_header(), header);
        assert_eq!(got.payload().len(), 60);
        assert_eq!(got.payload()[59], 29.5);
        // A block of a mebibyte fits the publisher opened for it.
        let big = WaveformHeader {
            channels: 1,
            samples_per_channel: 1 << 17,
            ..header
        };
        let mut block = loan(&publisher, big).unwrap();
        block.payload_mut()[(1 << 17) - 1] = -1.0;
        block.send().unwrap();
        let got = subscriber.receive().unwrap().expect("the big block");
        assert_eq!(got.payload().len() * 8, 1 << 20);
        assert_eq!(got.payload()[(1 << 17) - 1], -1.0);
        assert!(!big.is_empty());
    }
}
