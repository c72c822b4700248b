//! The CiA 402 (IEC 61800-7-201) drive state machine: the drive side decodes controlwords
//! into transitions, the bridge side decodes statuswords into states and picks the controlword
//! that moves a drive towards "operation enabled".

/// Modes of operation (0x6060): cyclic synchronous torque.
pub const MODE_CST: i8 = 10;

/// The cyclic synchronous mode a drive runs in (0x6060), chosen by `[drive] mode`: what the
/// loop's command sets and which loops the drive closes itself.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum OperatingMode {
    /// Cyclic synchronous torque: the loop's controller closes every loop and commands the
    /// rig's own input (the default for HIL: the controller under test sees the axis).
    #[default]
    Cst,
    /// Cyclic synchronous velocity: the drive closes its velocity loop; the loop sends a
    /// velocity set point.
    Csv,
    /// Cyclic synchronous position: the drive closes its position and velocity loops; the loop
    /// sends a position set point.
    Csp,
}

impl OperatingMode {
    /// The value of 0x6060 (and of 0x6061 once the drive runs in it).
    pub fn code(self) -> i8 {
        match self {
            OperatingMode::Csp => 8,
            OperatingMode::Csv => 9,
            OperatingMode::Cst => MODE_CST,
        }
    }

    pub fn of_code(code: i8) -> Option<OperatingMode> {
        [OperatingMode::Cst, OperatingMode::Csv, OperatingMode::Csp]
            .into_iter()
            .find(|m| m.code() == code)
    }

    /// Its bit in the supported drive modes (0x6502).
    pub fn supported_bit(self) -> u32 {
        1 << (self.code() - 1)
    }

    pub fn name(self) -> &'static str {
        match self {
            OperatingMode::Cst => "cyclic synchronous torque",
            OperatingMode::Csv => "cyclic synchronous velocity",
            OperatingMode::Csp => "cyclic synchronous position",
        }
    }

    /// The loop's command signal that is the drive's set point in this mode, in the units of
    /// the rig's position (`target_velocity`: per second); `None` in CST, whose command is the
    /// rig's own input.
    pub fn set_point(self) -> Option<&'static str> {
        match self {
            OperatingMode::Cst => None,
            OperatingMode::Csv => Some(TARGET_VELOCITY_SIGNAL),
            OperatingMode::Csp => Some(TARGET_POSITION_SIGNAL),
        }
    }
}

/// The command signal of a drive in CSP: target position (0x607A), in the rig's position unit.
pub const TARGET_POSITION_SIGNAL: &str = "target_position";
/// The command signal of a drive in CSV: target velocity (0x60FF), the rig's position unit per
/// second.
pub const TARGET_VELOCITY_SIGNAL: &str = "target_velocity";

/// Error code (0x603F) of a drive whose command watchdog expired (CiA 301 life guard error).
pub const ERROR_WATCHDOG: u16 = 0x8130;

/// Controlwords (0x6040) of the device control commands.
pub mod controlword {
    pub const DISABLE_VOLTAGE: u16 = 0x0000;
    pub const QUICK_STOP: u16 = 0x0002;
    pub const SHUTDOWN: u16 = 0x0006;
    pub const SWITCH_ON: u16 = 0x0007;
    pub const ENABLE_OPERATION: u16 = 0x000F;
    pub const FAULT_RESET: u16 = 0x0080;
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum State {
    NotReadyToSwitchOn,
    SwitchOnDisabled,
    ReadyToSwitchOn,
    SwitchedOn,
    OperationEnabled,
    QuickStopActive,
    FaultReactionActive,
    Fault,
}

impl State {
    /// Statusword (0x6041) bits 0-3, 5, 6 of this state, with "voltage enabled" (bit 4) where
    /// the power stage is on and "remote" (bit 9): the drive is under control of the link.
    pub fn statusword(self) -> u16 {
        const REMOTE: u16 = 1 << 9;
        const VOLTAGE: u16 = 1 << 4;
        REMOTE
            | match self {
                State::NotReadyToSwitchOn => 0x0000,
                State::SwitchOnDisabled => 0x0040,
                State::ReadyToSwitchOn => 0x0021,
                State::SwitchedOn => 0x0023 | VOLTAGE,
                State::OperationEnabled => 0x0027 | VOLTAGE,
                State::QuickStopActive => 0x0007 | VOLTAGE,
                State::FaultReactionActive => 0x000F | VOLTAGE,
                State::Fault => 0x0008,
            }
    }

    /// The state a statusword reports (the masks of CiA 402, Table 30).
    pub fn from_statusword(word: u16) -> State {
        match (word & 0x004F, word & 0x006F) {
            (0x0000, _) => State::NotReadyToSwitchOn,
            (0x0040, _) => State::SwitchOnDisabled,
            (0x000F, _) => State::FaultReactionActive,
            (0x0008, _) => State::Fault,
            (_, 0x0021) => State::ReadyToSwitchOn,
            (_, 0x0023) => State::SwitchedOn,
            (_, 0x0027) => State::OperationEnabled,
            (_, 0x0007) => State::QuickStopActive,
            _ => State::NotReadyToSwitchOn,
        }
    }

    /// The controlword that takes a drive in this state one transition closer to
    /// "operation enabled" (fault → reset → shutdown → switch on → enable).
    pub fn towards_enabled(self) -> u16 {
        match self {
            State::Fault | State::FaultReactionActive => controlword::FAULT_RESET,
            State::NotReadyToSwitchOn | State::SwitchOnDisabled => controlword::SHUTDOWN,
            State::ReadyToSwitchOn => controlword::SWITCH_ON,
            State::SwitchedOn | State::OperationEnabled | State::QuickStopActive => {
                controlword::ENABLE_OPERATION
            }
        }
    }
}

impl std::fmt::Display for State {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            State::NotReadyToSwitchOn => "not ready to switch on",
            State::SwitchOnDisabled => "switch on disabled",
            State::ReadyToSwitchOn => "ready to switch on",
            State::SwitchedOn => "switched on",
            State::OperationEnabled => "operation enabled",
            State::QuickStopActive => "quick stop active",
            State::FaultReactionActive => "fault reaction active",
            State::Fault => "fault",
        })
    }
}

/// The drive side: the device control state machine of one axis.
#[derive(Debug, Clone)]
pub struct DriveStateMachine {
    state: State,
    error_code: u16,
    last_controlword: u16,
}

impl Default for DriveStateMachine {
    fn default() -> Self {
        // Transitions 0 and 1 (self-test, initialisation) happen at power-on.
        DriveStateMachine {
            state: State::SwitchOnDisabled,
            error_code: 0,
            last_controlword: 0,
        }
    }
}

impl DriveStateMachine {
    pub fn state(&self) -> State {
        self.state
    }

    pub fn error_code(&self) -> u16 {
        self.error_code
    }

    pub fn statusword(&self) -> u16 {
        self.state.statusword()
    }

    /// The power stage follows the command only in "operation enabled".
    pub fn torque_enabled(&self) -> bool {
        self.state == State::OperationEnabled
    }

    /// A fault: the reaction (torque off) is immediate in this drive, so it lands in Fault.
    pub fn fault(&mut self, code: u16) {
        self.state = State::Fault;
        self.error_code = code;
    }

    /// Applies a controlword received from the link.
    pub fn apply(&mut self, word: u16) -> State {
        use State::*;
        let reset_edge = word & 0x0080 != 0 && self.last_controlword & 0x0080 == 0;
        self.last_controlword = word;
        let enable_voltage = word & 0x0002 != 0;
        let quick_stop_off = word & 0x0004 != 0; // bit 2 is "quick stop", active low
        let switch_on = word & 0x0001 != 0;
        let enable_op = word & 0x0008 != 0;
        let shutdown = word & 0x0087 == 0x0006;
        let switch_on_cmd = word & 0x008F == 0x0007;
        let enable_cmd = word & 0x008F == 0x000F;
        self.state = match self.state {
            Fault if reset_edge => {
                self.error_code = 0;
                SwitchOnDisabled // transition 15
            }
            Fault | FaultReactionActive => self.state,
            _ if !enable_voltage => SwitchOnDisabled, // transitions 7, 9, 10, 12
            OperationEnabled | SwitchedOn | ReadyToSwitchOn if !quick_stop_off => {
                if self.state == OperationEnabled {
                    QuickStopActive // transition 11
                } else {
                    SwitchOnDisabled // transitions 7, 10
                }
            }
            QuickStopActive if enable_cmd => OperationEnabled, // transition 16
            QuickStopActive => SwitchOnDisabled, // transition 12: the stop is complete
            SwitchOnDisabled if shutdown => ReadyToSwitchOn, // transition 2
            ReadyToSwitchOn if switch_on_cmd => SwitchedOn, // transition 3
            ReadyToSwitchOn if enable_cmd => OperationEnabled, // transitions 3 + 4
            SwitchedOn if enable_cmd => OperationEnabled, // transition 4
            SwitchedOn if shutdown => ReadyToSwitchOn, // transition 6
            OperationEnabled if !enable_op && switch_on => SwitchedOn, // transition 5
            OperationEnabled if shutdown => ReadyToSwitchOn, // transition 8
            other => other,
        };
        self.state
    }
}

#[cfg(test)]
mod tests {
    use super::controlword::*;
    use super::*;

    #[test]
    fn the_enable_sequence_reaches_operation_enabled() {
        let mut d = DriveStateMachine::default();
        assert_eq!(d.apply(SHUTDOWN), State::ReadyToSwitchOn);
        assert_eq!(d.apply(SWITCH_ON), State::SwitchedOn);
        assert!(!d.torque_enabled());
        assert_eq!(d.apply(ENABLE_OPERATION), State::OperationEnabled);
        assert!(d.torque_enabled());
        assert_eq!(d.apply(SWITCH_ON), State::SwitchedOn);
        assert_eq!(d.apply(ENABLE_OPERATION), State::OperationEnabled);
        assert_eq!(d.apply(DISABLE_VOLTAGE), State::SwitchOnDisabled);
    }

    #[test]
    fn enable_is_refused_out_of_order() {
        let mut d = DriveStateMachine::default();
        assert_eq!(d.apply(ENABLE_OPERATION), State::SwitchOnDisabled);
        assert_eq!(d.apply(SWITCH_ON), State::SwitchOnDisabled);
    }

    #[test]
    fn quick_stop_then_completion() {
        let mut d = DriveStateMachine::default();
        for w in [SHUTDOWN, SWITCH_ON, ENABLE_OPERATION] {
            d.apply(w);
        }
        assert_eq!(d.apply(QUICK_STOP), State::QuickStopActive);
        assert!(!d.torque_enabled());
        assert_eq!(d.apply(QUICK_STOP), State::SwitchOnDisabled);
    }

    #[test]
    fn a_fault_needs_a_reset_edge_and_a_new_enable() {
        let mut d = DriveStateMachine::default();
        for w in [SHUTDOWN, SWITCH_ON, ENABLE_OPERATION] {
            d.apply(w);
        }
        d.fault(ERROR_WATCHDOG);
        assert_eq!(d.state(), State::Fault);
        assert_eq!(d.error_code(), ERROR_WATCHDOG);
        assert_eq!(d.apply(ENABLE_OPERATION), State::Fault);
        assert_eq!(d.apply(FAULT_RESET), State::SwitchOnDisabled);
        assert_eq!(d.error_code(), 0);
        // Holding the reset bit is not a second edge.
        d.fault(ERROR_WATCHDOG);
        assert_eq!(d.apply(FAULT_RESET), State::Fault);
        assert_eq!(d.apply(SHUTDOWN), State::Fault);
        assert_eq!(d.apply(FAULT_RESET), State::SwitchOnDisabled);
    }

    #[test]
    fn statuswords_decode_to_their_states() {
        use State::*;
        for s in [
            NotReadyToSwitchOn,
            SwitchOnDisabled,
            ReadyToSwitchOn,
            SwitchedOn,
            OperationEnabled,
            QuickStopActive,
            FaultReactionActive,
            Fault,
        ] {
            assert_eq!(State::from_statusword(s.statusword()), s, "{s}");
        }
    }

    #[test]
    fn the_bridge_walks_any_state_to_enabled() {
        use State::*;
        for start in [SwitchOnDisabled, ReadyToSwitchOn, SwitchedOn, Fault] {
            let mut d = DriveStateMachine::default();
            if start == Fault {
                d.fault(ERROR_WATCHDOG);
            } else {
                while d.state() != start {
                    let w = d.state().towards_enabled();
                    d.apply(w);
                }
            }
            let mut steps = 0;
            while !d.torque_enabled() {
                let w = d.state().towards_enabled();
                d.apply(w);
                steps += 1;
                assert!(steps <= 4, "stuck in {}", d.state());
            }
        }
    }
}
