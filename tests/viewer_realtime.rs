//! A 10 kHz real-time run of 60 s with logger and bridge attached loses nothing in either file.

use hil_tests::*;

#[test]
fn ten_kilohertz_for_a_minute_loses_no_sample() {
    let dir = scratch("viewer-rt10k");
    let name = loop_name("rt10k");
    let out = dir.display().to_string();
    let rrd = dir.join("run.rrd");
    hil_ok(&[
        "up",
        "--plant",
        "sim",
        "--mode",
        "realtime",
        "--rate-hz",
        "10000",
        "--duration",
        "60",
        "--scenario",
        "p2p",
        "--loop",
        &name,
        "--out",
        &out,
        "--rrd",
        rrd.to_str().unwrap(),
        "--quiet",
    ]);
    let s = summary(&dir);
    assert_eq!(s["ticks"], 600_000);
    assert_eq!(s["lost"], 0);
    for stream in ["reference", "sensor", "truth", "command", "timing"] {
        assert_eq!(s["streams"][stream]["logged"], 600_000, "{stream}");
        let viewed = s["streams"][stream]["received"]["viewer"].as_u64().unwrap();
        // References run ahead of the loop; the ones past its end are not ticks.
        assert!(
            viewed == 600_000 || (stream == "reference" && viewed > 600_000),
            "{stream}"
        );
    }
    python_check(&dir.join("run.mcap"), 600_000);
    let mut entities = EMPS_ENTITIES.to_vec();
    entities.extend([
        "timing/latency_us",
        "timing/wake_late_us",
        "timing/deadline_missed",
    ]);
    python_check_rrd(&rrd, 600_000, &entities);
    println!(
        "10 kHz, 60 s: {} deadline misses, wake-up lateness p99 {} ns, mcap {} bytes, rrd {} bytes",
        s["deadline_misses"],
        s["wake_lateness_ns"]["p99_ns"],
        std::fs::metadata(dir.join("run.mcap")).unwrap().len(),
        std::fs::metadata(&rrd).unwrap().len()
    );
}
