//! Property tests over the readers of user input (a fuzzing stand-in that runs in CI): the CSV
//! reader, the configuration parser, the MCAP reader, the drive-link frame decoder and the
//! emulated EtherCAT SubDevice return a value or an error for any input, never panic, and
//! their errors are one line.

use hil_drive_link::frame::{FRAME_BYTES, LinkFrame, MAGIC, PROTOCOL_VERSION};
use hil_plan::settings::{LoopFile, parse_toml};
use hil_recording::Recording;
use hil_scenarios::table::Table;
use proptest::prelude::*;

use hil_ethercat::esc::{AlState, Application, Esc, EscConfig};
use hil_ethercat::od::ObjectDictionary;
use hil_ethercat::{servo, wire};

/// A SubDevice whose application does nothing: the ESC, SII, mailbox and SDO server are what
/// is under test.
struct Idle;

impl Application for Idle {
    fn outputs(&mut self, _od: &mut ObjectDictionary, _operational: bool) {}
    fn state_changed(&mut self, _od: &mut ObjectDictionary, _state: AlState) {}
}

fn subdevice() -> Esc<Idle> {
    let rig = hil_rig::RigConfig::EmpsLqg(Default::default());
    let names = |n: &[&str]| n.iter().map(|s| s.to_string()).collect::<Vec<_>>();
    let sensors = servo::carriers(
        &rig,
        &[],
        &names(&["position_m", "tacho_v"]),
        "sensor signal",
    )
    .unwrap();
    let inputs = servo::carriers(&rig, &[], &names(&["u_servo_v"]), "input").unwrap();
    let od = servo::dictionary(servo::EMULATED, "fuzzed servo", &sensors, &inputs);
    let config = EscConfig {
        identity: servo::EMULATED,
        name: "fuzzed servo".into(),
        dc: true,
        cycle_within_frame: true,
        sdo_info: true,
    };
    Esc::new(&config, od, Idle)
}

/// A datagram of any command to any address, with data, as a MainDevice could send it.
fn datagram() -> impl Strategy<Value = (u8, u8, u16, u16, Vec<u8>)> {
    (
        0u8..16,
        any::<u8>(),
        prop_oneof![Just(0u16), Just(0x1000u16), any::<u16>()],
        prop_oneof![
            0x0000u16..0x0140,
            0x0500u16..0x0510,
            0x0600u16..0x0700,
            0x0800u16..0x0880,
            0x0900u16..0x09B0,
            0x1000u16..0x1300,
            any::<u16>(),
        ],
        proptest::collection::vec(any::<u8>(), 0..160),
    )
}

/// 3000 cases per property in CI; `HIL_FUZZ_CASES=1000000` for a long run.
fn fuzz_cases() -> u32 {
    std::env::var("HIL_FUZZ_CASES")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(3000)
}

fn one_line(e: impl std::fmt::Display) -> bool {
    !e.to_string().contains('\n')
}

proptest! {
    #![proptest_config(ProptestConfig { cases: fuzz_cases(), ..ProptestConfig::default() })]

    #[test]
    fn csv_reader_never_panics(text in "(#[^\n]*\n)?[a-z_,]{0,20}\n([-0-9.e,x ]{0,30}\n){0,8}") {
        match Table::parse(&text, "fuzz.csv") {
            Ok(t) => {
                prop_assert!(t.rows() > 0);
                for column in &t.data {
                    prop_assert_eq!(column.len(), t.rows());
                }
            }
            Err(e) => prop_assert!(one_line(&e), "{e}"),
        }
    }

    #[test]
    fn csv_reader_survives_arbitrary_bytes(bytes in proptest::collection::vec(any::<u8>(), 0..400)) {
        let text = String::from_utf8_lossy(&bytes);
        if let Err(e) = Table::parse(&text, "fuzz.csv") {
            prop_assert!(one_line(&e), "{e}");
        }
    }

    #[test]
    fn config_parser_never_panics(text in "(\\[(loop|rig|controller|scenario|x)\\]\n)?([a-z_]{1,12} = (\"[a-z-]{0,8}\"|-?[0-9.]{1,6}|true|\\[\\]|\\{\\}))?\n{0,2}") {
        if let Err(e) = parse_toml::<LoopFile>(&text, "fuzz.toml") {
            prop_assert!(one_line(&e), "{e}");
        }
    }

    #[test]
    fn mcap_reader_never_panics_on_damaged_recordings(
        cut in 0usize..100_000,
        flip in proptest::collection::vec((0usize..100_000, any::<u8>()), 0..4),
    ) {
        let mut bytes = valid_recording().to_vec();
        for (at, value) in flip {
            let i = at % bytes.len();
            bytes[i] = value;
        }
        bytes.truncate(cut.min(bytes.len()));
        if let Err(e) = Recording::parse(&bytes, "fuzz.mcap") {
            prop_assert!(one_line(&e), "{e}");
        }
    }

    #[test]
    fn drive_frame_decoder_survives_arbitrary_datagrams(
        bytes in proptest::collection::vec(any::<u8>(), 0..300),
    ) {
        if let Err(e) = LinkFrame::decode(&bytes) {
            prop_assert!(one_line(&e), "{e}");
        }
    }

    #[test]
    fn the_ethercat_subdevice_survives_arbitrary_frames(
        bytes in proptest::collection::vec(any::<u8>(), 0..600),
    ) {
        let mut esc = subdevice();
        let mut frame = bytes.clone();
        if let Err(e) = esc.process(&mut frame) {
            prop_assert!(one_line(&e), "{e}");
            prop_assert_eq!(frame, bytes, "a refused frame is not touched");
        }
    }

    /// Well-formed frames of any datagrams, sequences of them and damaged copies: the device
    /// answers or refuses each, whatever state earlier frames left it in (AL requests, SII
    /// commands, sync manager and FMMU set-ups, mailbox requests of any content).
    #[test]
    fn the_ethercat_subdevice_survives_any_sequence_of_datagrams(
        frames in proptest::collection::vec(
            (proptest::collection::vec(datagram(), 1..5), proptest::option::of((0usize..400, any::<u8>()))),
            1..12,
        ),
    ) {
        let mut esc = subdevice();
        for (datagrams, damage) in frames {
            let list: Vec<(wire::Command, u8, u16, u16, &[u8])> = datagrams
                .iter()
                .filter_map(|(code, idx, adp, ado, data)| {
                    wire::Command::from_code(*code).map(|c| (c, *idx, *adp, *ado, data.as_slice()))
                })
                .collect();
            if list.is_empty() {
                continue;
            }
            let mut frame = wire::build([0x10; 6], &list);
            if let Some((at, value)) = damage {
                let i = at % frame.len();
                frame[i] = value;
            }
            match esc.process(&mut frame) {
                Ok(()) => prop_assert_eq!(frame[6] & 0x02, 0x02, "a reply is marked as a SubDevice's"),
                Err(e) => prop_assert!(one_line(&e), "{e}"),
            }
        }
    }

    /// Past the checksum: any body with a valid header and CRC decodes to a frame whose
    /// fields are in range, or to an error, and a decoded frame encodes to itself.
    #[test]
    fn drive_frame_decoder_checks_every_field_behind_a_valid_checksum(
        body in proptest::collection::vec(any::<u8>(), FRAME_BYTES - 4),
        kind in 0u8..12,
        len in 0u8..20,
    ) {
        let mut bytes = body;
        bytes[..4].copy_from_slice(&MAGIC);
        bytes[4] = PROTOCOL_VERSION;
        bytes[5] = kind;
        bytes[6] = len;
        let crc = crc32fast::hash(&bytes);
        bytes.extend_from_slice(&crc.to_le_bytes());
        match LinkFrame::decode(&bytes) {
            Ok(frame) => {
                prop_assert!(frame.values().len() <= hil_contract::MAX_SIGNALS);
                prop_assert!(frame.values().iter().all(|v| v.is_finite()));
                prop_assert_eq!(LinkFrame::decode(&frame.encode()), Ok(frame));
            }
            Err(e) => prop_assert!(one_line(&e), "{e}"),
        }
    }
}

/// A small real recording, made once with the product's own recorder.
fn valid_recording() -> &'static [u8] {
    use std::sync::OnceLock;
    static BYTES: OnceLock<Vec<u8>> = OnceLock::new();
    BYTES.get_or_init(|| {
        use hil_contract::{Frame, Layout, Stream};
        let layout = Layout::new(["position_m", "velocity_m_s"]);
        let mut sink = std::io::Cursor::new(Vec::new());
        {
            let mut rec = hil_recording::Recorder::new(
                &mut sink,
                "fuzz.mcap",
                "fuzz",
                &[(Stream::Sensor, &layout)],
                &Default::default(),
            )
            .unwrap();
            for k in 0..2000u64 {
                rec.write(Stream::Sensor, &Frame::new(k, k * 1000, &[k as f64, 1.0]))
                    .unwrap();
            }
            rec.finish(2000, "complete", None).unwrap();
        }
        sink.into_inner()
    })
}
