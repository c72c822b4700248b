//! The process data exchange of a bus in OP: one frame of an LRW over the FMMUs' logical
//! range, an FPRD of the drive's AL status (0x0130–0x0135: state and status code) and one of
//! its distributed clock's system time (0x0910), sent
//! and received on the calling thread through a raw socket of its own. ethercrab's
//! `tx_rx` hands each frame to the frame thread and back, two thread wake-ups a cycle; here the
//! cycle's frame goes out and comes back on the loop's own thread, as a real-time MainDevice's
//! cyclic task does. The frame thread leaves these frames alone: they carry a source address of
//! their own ([`SOURCE`]).

use std::sync::Arc;
use std::sync::atomic::Ordering;
use std::time::Duration;

use hil_transport::clock::now_ns;

use super::{BusError, FrameCounts};
use crate::socket::RawSocket;
use crate::wire::{self, Command, ETHERNET_HEADER};

/// The cyclic frames' source MAC address (ethercrab's is 10:10:10:10:10:10); a SubDevice
/// returns it with the locally administered bit set.
pub(crate) const SOURCE: [u8; 6] = [0x10, 0x10, 0x10, 0x10, 0x10, 0x11];

/// Whether a frame on the wire is a cyclic frame of this module or its reply.
pub(crate) fn is_ours(frame: &[u8]) -> bool {
    frame
        .get(6..12)
        .is_some_and(|src| src[1..] == SOURCE[1..] && src[0] & !0x02 == SOURCE[0])
}

/// The FMMU registers (ETG.1000.4 §6.6): 16 bytes each from 0x0600.
const FMMU: u16 = 0x0600;
const FMMU_COUNT: u16 = 4;
/// The first datagram's header, after the Ethernet and EtherCAT headers: its data follow.
const DATA: usize = ETHERNET_HEADER + 2 + 10;
/// AL status, its reserved word and the AL status code (ETG.1000.4 §6.4).
const AL_STATUS: u16 = 0x0130;
const AL_STATUS_BYTES: usize = 6;
/// The distributed clock's system time (ETG.1000.4 §6.8).
const SYSTEM_TIME: u16 = 0x0910;

/// What a cyclic frame brought back beside the input image.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) struct Reply {
    /// Of the LRW: 3 when the drive read the outputs and wrote the inputs.
    pub working_counter: u16,
    /// The drive's AL state (1 INIT, 2 PRE-OP, 4 SAFE-OP, 8 OP) and its status code.
    pub al_state: u8,
    pub al_code: u16,
    /// The drive's system time as the frame passed it.
    pub dc_time: u64,
}

pub(crate) struct CyclicFrame {
    socket: RawSocket,
    frame: Vec<u8>,
    reply: Vec<u8>,
    /// The outputs' and the inputs' bytes in the datagram's data.
    outputs: (usize, usize),
    inputs: (usize, usize),
    /// Where the LRW's working counter and the AL status lie in the frame.
    wkc_at: usize,
    al_at: usize,
    time_at: usize,
    index: u8,
    timeout: Duration,
    counts: Arc<FrameCounts>,
}

/// One FMMU as the MainDevice configured it.
struct Fmmu {
    logical: u32,
    len: u16,
    reads: bool,
}

impl CyclicFrame {
    /// The LRW of the group's one SubDevice, laid out from its FMMUs.
    pub(crate) async fn open<S>(
        sd: &ethercrab::SubDeviceRef<'_, S>,
        interface: &str,
        timeout: Duration,
        counts: Arc<FrameCounts>,
    ) -> Result<CyclicFrame, BusError>
    where
        S: std::ops::Deref<Target = ethercrab::SubDevice>,
    {
        let bus = |what: &'static str| {
            move |e: ethercrab::error::Error| BusError::Bus {
                interface: interface.to_string(),
                what,
                detail: e.to_string(),
            }
        };

        let mut fmmus = Vec::new();
        for n in 0..FMMU_COUNT {
            let at = FMMU + 16 * n;
            let active: u8 = sd
                .register_read(at + 12)
                .await
                .map_err(bus("reading an FMMU"))?;
            if active & 1 == 0 {
                continue;
            }
            let logical: u32 = sd.register_read(at).await.map_err(bus("reading an FMMU"))?;
            let len: u16 = sd
                .register_read(at + 4)
                .await
                .map_err(bus("reading an FMMU"))?;
            let kind: u8 = sd
                .register_read(at + 11)
                .await
                .map_err(bus("reading an FMMU"))?;
            fmmus.push(Fmmu {
                logical,
                len,
                reads: kind & 1 != 0,
            });
        }
        let drive = |reason: &str| BusError::Drive {
            interface: interface.to_string(),
            reason: reason.to_string(),
        };
        let (Some(out), Some(inp)) = (
            fmmus.iter().find(|f| !f.reads),
            fmmus.iter().find(|f| f.reads),
        ) else {
            return Err(drive("the drive has no output and input FMMU in OP"));
        };
        let start = out.logical.min(inp.logical);
        let end = (out.logical + u32::from(out.len)).max(inp.logical + u32::from(inp.len));
        let data = vec![0u8; (end - start) as usize];
        let socket = RawSocket::open(interface).map_err(|source| BusError::Socket {
            interface: interface.to_string(),
            source,
        })?;
        // An LRW's 32-bit logical address travels where a device address's ADP and ADO do.
        let station = sd.configured_address();
        let frame = wire::build(
            SOURCE,
            &[
                (Command::Lrw, 0, start as u16, (start >> 16) as u16, &data),
                (Command::Fprd, 0, station, AL_STATUS, &[0; AL_STATUS_BYTES]),
                (Command::Fprd, 0, station, SYSTEM_TIME, &[0; 8]),
            ],
        );
        let wkc_at = DATA + data.len();
        let al_at = wkc_at + 2 + 10;
        Ok(CyclicFrame {
            wkc_at,
            al_at,
            time_at: al_at + AL_STATUS_BYTES + 2 + 10,
            socket,
            reply: vec![0u8; frame.len().max(1536)],
            frame,
            outputs: ((out.logical - start) as usize, usize::from(out.len)),
            inputs: ((inp.logical - start) as usize, usize::from(inp.len)),
            index: 0,
            timeout,
            counts,
        })
    }

    /// The output image the next exchange sends.
    pub(crate) fn outputs(&mut self) -> &mut [u8] {
        let (at, n) = self.outputs;
        &mut self.frame[DATA + at..DATA + at + n]
    }

    /// The input image of the last reply.
    pub(crate) fn inputs(&self) -> &[u8] {
        let (at, n) = self.inputs;
        &self.reply[DATA + at..DATA + at + n]
    }

    /// Sends the frame and waits for its reply; what came back, or `None` when nothing did
    /// within the timeout. A reply to an earlier frame that comes now is late.
    pub(crate) fn exchange(&mut self) -> std::io::Result<Option<Reply>> {
        self.index = self.index.wrapping_add(1);
        self.frame[ETHERNET_HEADER + 2 + 1] = self.index;
        let (wkc_at, al_at, time_at) = (self.wkc_at, self.al_at, self.time_at);
        self.frame[wkc_at..wkc_at + 2].copy_from_slice(&[0, 0]);
        // Each datagram's data and working counter as the MainDevice sends them: zero.
        self.frame[al_at..al_at + AL_STATUS_BYTES + 2].fill(0);
        self.frame[time_at..time_at + 8 + 2].fill(0);
        match self.socket.send(&self.frame) {
            Ok(()) => {}
            // The link is down (a cable cut, the NIC gone): the kernel takes no frame, or
            // none more into its full queue. The frame is lost as on the wire, and the
            // drive's silence is the loop's to judge.
            Err(e) if matches!(e.raw_os_error(), Some(libc::ENETDOWN | libc::ENOBUFS)) => {
                return Ok(None);
            }
            Err(e) => return Err(e),
        }
        self.counts.sent.fetch_add(1, Ordering::Relaxed);
        let deadline = now_ns() + self.timeout.as_nanos() as u64;
        loop {
            let Some(n) = self.socket.recv(&mut self.reply, Some(deadline))? else {
                return Ok(None);
            };
            let frame = &self.reply[..n];
            // Only a SubDevice's reply (the locally administered bit) to a cyclic frame.
            if n != self.frame.len() || !is_ours(frame) || frame[6] & 0x02 == 0 {
                continue;
            }
            self.counts.replies.fetch_add(1, Ordering::Relaxed);
            if frame[ETHERNET_HEADER + 2 + 1] != self.index {
                self.counts.late.fetch_add(1, Ordering::Relaxed);
                continue;
            }
            let u16_at = |at: usize| u16::from_le_bytes([frame[at], frame[at + 1]]);
            return Ok(Some(Reply {
                working_counter: u16_at(wkc_at),
                al_state: frame[al_at] & 0x0F,
                al_code: u16_at(al_at + 4),
                dc_time: u64::from_le_bytes(
                    frame[time_at..time_at + 8].try_into().unwrap_or([0; 8]),
                ),
            }));
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_cyclic_frames_and_their_replies_are_told_from_ethercrabs() {
        let mut frame = wire::build(SOURCE, &[(Command::Lrw, 1, 0, 0, &[0; 4])]);
        assert!(is_ours(&frame));
        frame[6] |= 0x02;
        assert!(is_ours(&frame), "the reply");
        let ethercrab = wire::build([0x10; 6], &[(Command::Lrw, 1, 0, 0, &[0; 4])]);
        assert!(!is_ours(&ethercrab));
        assert_eq!(&frame[DATA..DATA + 4], &[0; 4]);
    }
}
