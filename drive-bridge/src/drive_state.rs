//! What the bridge makes of the drive's statusword, whatever the link: faults counted with
//! their tick and code, recoveries, and whether the loop must end by policy.

use hil_drive_link::OnFault;
use hil_drive_link::cia402::State;

#[derive(Debug, Clone, serde::Serialize)]
pub struct FaultEvent {
    pub tick: u64,
    pub error_code: u16,
    pub state: String,
}

/// Faults and recoveries seen on the drive, as the summary's `link` object lists them.
#[derive(Debug, Default, serde::Serialize)]
pub struct FaultLog {
    pub faults: Vec<FaultEvent>,
    pub recoveries: u64,
}

impl FaultLog {
    /// The drive went from `was` to `now` at `tick`: a fault is logged, back in "operation
    /// enabled" after one is a recovery. Returns why the loop must end under `on_fault`, once
    /// this tick is complete (so that the recording shows the tick that saw it).
    pub fn observe(
        &mut self,
        was: State,
        now: State,
        tick: u64,
        error_code: u16,
        on_fault: OnFault,
        link: &str,
    ) -> Option<String> {
        let faulted = |s: State| matches!(s, State::Fault | State::FaultReactionActive);
        if faulted(now) && !faulted(was) {
            self.faults.push(FaultEvent {
                tick,
                error_code,
                state: now.to_string(),
            });
            eprintln!("hil-drive-bridge: drive fault {error_code:#06x} ({now}) at tick {tick}");
        }
        if now == State::OperationEnabled && was != State::OperationEnabled {
            self.recoveries += 1;
            eprintln!("hil-drive-bridge: drive enabled again at tick {tick}");
        }
        (now != State::OperationEnabled && on_fault == OnFault::Stop).then(|| {
            format!(
                "the drive at {link} left operation enabled at tick {tick}: {now}, error code \
                 {error_code:#06x}"
            )
        })
    }
}
