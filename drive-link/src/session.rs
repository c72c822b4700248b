//! The bridge's side of a session with one drive: configure it, walk its state machine to
//! "operation enabled" over the acyclic exchange, start the cycle, exchange command and
//! feedback frames, and stop it. Frames of other sessions, damaged frames and frames that are
//! not for this end are counted and dropped here; what a feedback frame means for the loop
//! (which tick, held or fresh) is the caller's business.

use hil_transport::clock::now_ns;

use crate::cia402::{MODE_CST, State};
use crate::frame::{Kind, LinkFrame, name_from_values};
use crate::transport::Transport;

/// What the bridge asks of the drive.
#[derive(Debug, Clone)]
pub struct Setup {
    pub cycle_ns: u64,
    pub lockstep: bool,
    pub watchdog_cycles: u32,
    pub deadline_fraction: f64,
    /// The drive gives up on a master silent for this long (lockstep: and faults).
    pub master_timeout_s: f64,
    /// Inputs per command (target torque first).
    pub command_len: usize,
    /// The rig the loop's models describe; the drive must say it is that rig.
    pub rig: String,
    pub sensor_len: usize,
}

#[derive(Debug, thiserror::Error)]
pub enum SessionError {
    #[error("{0}: {1}")]
    Io(&'static str, std::io::Error),
    #[error("no answer from the drive at {link} within {waited_s:.1} s ({what})")]
    NoAnswer {
        link: String,
        waited_s: f64,
        what: &'static str,
    },
    #[error("the drive at {link} is rig `{found}`, the loop is configured for `{expected}`")]
    WrongRig {
        link: String,
        expected: String,
        found: String,
    },
    #[error("the drive at {link} reports {found} feedback signals, rig `{rig}` has {expected}")]
    WrongSignals {
        link: String,
        rig: String,
        expected: usize,
        found: usize,
    },
}

/// Frames the session dropped before they reached the caller.
#[derive(Debug, Clone, Copy, Default, serde::Serialize)]
pub struct Dropped {
    /// Failed the checksum or another decoder check.
    pub corrupt: u64,
    /// Well-formed, but of another session or a kind the bridge does not take.
    pub foreign: u64,
}

pub struct Session<T: Transport> {
    transport: T,
    id: u32,
    setup: Setup,
    pub dropped: Dropped,
    last_sent: Option<LinkFrame>,
    buf: [u8; 2048],
}

impl<T: Transport> Session<T> {
    /// Configures the drive: Configure is sent every 50 ms until it is acknowledged.
    pub fn open(transport: T, setup: Setup, timeout_ns: u64) -> Result<Self, SessionError> {
        let id = session_id();
        let mut s = Session {
            transport,
            id,
            setup,
            dropped: Dropped::default(),
            last_sent: None,
            buf: [0; 2048],
        };
        let mut configure = LinkFrame::new(Kind::Configure, id);
        configure.seq = s.setup.cycle_ns;
        configure.word = u16::from(s.setup.lockstep);
        configure.applied = i64::from(s.setup.watchdog_cycles);
        configure.mode = MODE_CST;
        configure = configure.with_values(&[
            s.setup.deadline_fraction,
            s.setup.master_timeout_s,
            s.setup.command_len as f64,
        ]);
        let ack = s.exchange(configure, Kind::ConfigureAck, timeout_ns, "configure")?;
        let found = name_from_values(ack.values());
        let link = s.transport.describe();
        if found != s.setup.rig {
            return Err(SessionError::WrongRig {
                link,
                expected: s.setup.rig.clone(),
                found,
            });
        }
        if ack.seq as usize != s.setup.sensor_len {
            return Err(SessionError::WrongSignals {
                link,
                rig: s.setup.rig.clone(),
                expected: s.setup.sensor_len,
                found: ack.seq as usize,
            });
        }
        Ok(s)
    }

    pub fn describe(&self) -> String {
        self.transport.describe()
    }

    /// Walks the drive to "operation enabled" with acyclic controlwords.
    pub fn enable(&mut self, timeout_ns: u64) -> Result<(), SessionError> {
        let until = now_ns() + timeout_ns;
        let mut state = State::SwitchOnDisabled;
        for _ in 0..8 {
            let mut control = LinkFrame::new(Kind::Control, self.id);
            control.word = state.towards_enabled();
            control.mode = MODE_CST;
            let left = until.saturating_sub(now_ns()).max(1);
            let reply = self.exchange(control, Kind::State, left, "enable")?;
            state = State::from_statusword(reply.word);
            if state == State::OperationEnabled {
                return Ok(());
            }
        }
        Err(SessionError::NoAnswer {
            link: self.transport.describe(),
            waited_s: timeout_ns as f64 * 1e-9,
            what: "the drive does not reach operation enabled",
        })
    }

    /// Starts the cycle. Feedback 0 follows; [`Session::resend`] repeats the Start until it does.
    pub fn start(&mut self) -> Result<(), SessionError> {
        self.send(LinkFrame::new(Kind::Start, self.id))
    }

    pub fn send_command(
        &mut self,
        tick: u64,
        controlword: u16,
        inputs: &[f64],
    ) -> Result<(), SessionError> {
        let mut frame = LinkFrame::new(Kind::Command, self.id).with_values(inputs);
        frame.seq = tick;
        frame.word = controlword;
        frame.mode = MODE_CST;
        self.send(frame)
    }

    /// Sends the last frame again (lockstep retransmission), stamped anew so that the round
    /// trip of its answer is measured from the resend.
    pub fn resend(&mut self) -> Result<(), SessionError> {
        match self.last_sent {
            Some(frame) => self.send(frame),
            None => Ok(()),
        }
    }

    /// The next feedback frame of this session, or `None` at the deadline.
    pub fn next_feedback(
        &mut self,
        deadline_ns: Option<u64>,
    ) -> Result<Option<(LinkFrame, u64)>, SessionError> {
        loop {
            let Some(frame) = self.recv(deadline_ns)? else {
                return Ok(None);
            };
            if frame.kind == Kind::Feedback {
                return Ok(Some((frame, now_ns())));
            }
            self.dropped.foreign += 1;
        }
    }

    /// Ends the session: Stop until StopAck. Feedback that arrives meanwhile goes to `late`,
    /// so that a frame still in flight is counted, not lost.
    pub fn stop(
        &mut self,
        timeout_ns: u64,
        mut late: impl FnMut(&LinkFrame),
    ) -> Result<(), SessionError> {
        let until = now_ns() + timeout_ns;
        let stop = LinkFrame::new(Kind::Stop, self.id);
        self.send(stop)?;
        let mut next_send = now_ns() + 50_000_000;
        while now_ns() < until {
            match self.recv(Some(next_send.min(until)))? {
                Some(f) if f.kind == Kind::StopAck => return Ok(()),
                Some(f) if f.kind == Kind::Feedback => late(&f),
                Some(_) => self.dropped.foreign += 1,
                None => {
                    self.send(stop)?;
                    next_send = now_ns() + 50_000_000;
                }
            }
        }
        Err(SessionError::NoAnswer {
            link: self.transport.describe(),
            waited_s: timeout_ns as f64 * 1e-9,
            what: "stop",
        })
    }

    fn send(&mut self, mut frame: LinkFrame) -> Result<(), SessionError> {
        frame.stamp_ns = now_ns();
        let bytes = frame.encode();
        self.last_sent = Some(frame);
        self.transport
            .send(&bytes)
            .map_err(|e| SessionError::Io("sending to the drive", e))
    }

    /// One valid frame of this session from the drive.
    fn recv(&mut self, deadline_ns: Option<u64>) -> Result<Option<LinkFrame>, SessionError> {
        loop {
            let n = match self.transport.recv(&mut self.buf, deadline_ns) {
                Ok(Some(n)) => n,
                Ok(None) => return Ok(None),
                Err(e) => return Err(SessionError::Io("receiving from the drive", e)),
            };
            match LinkFrame::decode(&self.buf[..n]) {
                Ok(f) if f.session == self.id => return Ok(Some(f)),
                Ok(_) => self.dropped.foreign += 1,
                Err(_) => self.dropped.corrupt += 1,
            }
            if deadline_ns.is_some_and(|d| now_ns() >= d) {
                return Ok(None);
            }
        }
    }

    /// Request and answer with retries every 50 ms until `timeout_ns`.
    fn exchange(
        &mut self,
        request: LinkFrame,
        answer: Kind,
        timeout_ns: u64,
        what: &'static str,
    ) -> Result<LinkFrame, SessionError> {
        let until = now_ns() + timeout_ns;
        while now_ns() < until {
            self.send(request)?;
            let retry = (now_ns() + 50_000_000).min(until);
            while let Some(f) = self.recv(Some(retry))? {
                if f.kind == answer {
                    return Ok(f);
                }
                self.dropped.foreign += 1;
            }
        }
        Err(SessionError::NoAnswer {
            link: self.transport.describe(),
            waited_s: timeout_ns as f64 * 1e-9,
            what,
        })
    }
}

/// A session id that differs between runs and between bridges started at once.
fn session_id() -> u32 {
    let t = now_ns();
    let mixed = (t ^ (u64::from(std::process::id()) << 32)).wrapping_mul(0x9E37_79B9_7F4A_7C15);
    ((mixed >> 32) as u32).max(1)
}
