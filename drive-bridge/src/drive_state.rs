//! What the bridge makes of the drive's statusword, whatever the link: faults counted with
//! their tick and code, recoveries, and whether the loop must end by policy.

use hil_drive_link::OnFault;
use hil_drive_link::cia402::State;
use hil_runtime::report::{DriveFault, DriveFaults};

/// The drive went from `was` to `now` at `tick`: a fault is logged in `log`, back in
/// "operation enabled" after one is a recovery. Returns why the loop must end under
/// `on_fault`, once this tick is complete (so that the recording shows the tick that saw it).
pub fn observe(
    log: &mut DriveFaults,
    was: State,
    now: State,
    tick: u64,
    error_code: u16,
    on_fault: OnFault,
    link: &str,
) -> Option<String> {
    let faulted = |s: State| matches!(s, State::Fault | State::FaultReactionActive);
    if faulted(now) && !faulted(was) {
        log.faults.push(DriveFault {
            tick,
            error_code,
            state: now.to_string(),
        });
        eprintln!("hil-drive-bridge: drive fault {error_code:#06x} ({now}) at tick {tick}");
    }
    if now == State::OperationEnabled && was != State::OperationEnabled {
        log.recoveries += 1;
        eprintln!("hil-drive-bridge: drive enabled again at tick {tick}");
    }
    (now != State::OperationEnabled && on_fault == OnFault::Stop).then(|| {
        format!(
            "the drive at {link} left operation enabled at tick {tick}: {now}, error code \
                 {error_code:#06x}"
        )
    })
}
