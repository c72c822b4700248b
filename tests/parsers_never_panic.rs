//! Property tests over the readers of user input (a fuzzing stand-in that runs in CI): the CSV
//! reader, the configuration parser and the MCAP reader return a value or an error for any
//! input, never panic, and their errors are one line.

use hil_logger::Recording;
use hil_refgen::table::Table;
use hil_services::settings::{LoopFile, parse_toml};
use proptest::prelude::*;

fn one_line(e: impl std::fmt::Display) -> bool {
    !e.to_string().contains('\n')
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 3000, ..ProptestConfig::default() })]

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
}

/// A small real recording, made once with the product's own recorder.
fn valid_recording() -> &'static [u8] {
    use std::sync::OnceLock;
    static BYTES: OnceLock<Vec<u8>> = OnceLock::new();
    BYTES.get_or_init(|| {
        use hil_services::{Frame, Layout, Stream};
        let layout = Layout::new(["position_m", "velocity_m_s"]);
        let mut sink = std::io::Cursor::new(Vec::new());
        {
            let mut rec = hil_logger::Recorder::new(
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
            rec.finish().unwrap();
        }
        sink.into_inner()
    })
}
