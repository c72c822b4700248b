//! One plan for every process of a loop: processes started by hand with a rig's flags and
//! `hil up` with the same flags resolve the same loop, rate included, so their recordings are
//! the same bytes; and the layering of the crates keeps what a process links to what it runs.

use std::collections::{BTreeMap, BTreeSet};
use std::path::Path;
use std::process::{Command, Stdio};

use hil_tests::*;

/// Starts logger, reference generator, controller and plant by hand with `flags` and waits
/// for them; the recording goes to `mcap`.
fn by_hand(flags: &[&str], mcap: &Path) {
    let start = |binary: &str, extra: &[&str]| {
        Command::new(bin(binary))
            .args(flags)
            .args(extra)
            .stderr(Stdio::piped())
            .spawn()
            .unwrap_or_else(|e| panic!("{binary}: {e}"))
    };
    let children = [
        (
            "hil-logger",
            start("hil-logger", &["--mcap", mcap.to_str().unwrap()]),
        ),
        ("hil-refgen", start("hil-refgen", &[])),
        ("hil-ctrl", start("hil-ctrl", &[])),
        ("hil-plant", start("hil-plant", &[])),
    ];
    for (binary, child) in children {
        let out = child.wait_with_output().unwrap();
        assert!(
            out.status.success(),
            "{binary}: {}",
            String::from_utf8_lossy(&out.stderr)
        );
    }
}

#[test]
fn processes_started_by_hand_and_hil_up_record_the_same_loop_for_every_rig() {
    let dir = scratch("plan-by-hand");
    let described = repo_file("docs/rigs/lab-axis.toml");
    let cases: [(&str, Vec<&str>, f64); 4] = [
        ("emps", vec!["--scenario", "p2p", "--ticks", "3000"], 1000.0),
        (
            "emps-lqg",
            vec![
                "--rig",
                "emps-lqg",
                "--controller",
                "disturbance_ff",
                "--scenario",
                "track1",
                "--ticks",
                "3000",
            ],
            1e9 / 300_000.0,
        ),
        (
            "ells",
            vec![
                "--rig",
                "ells",
                "--controller",
                "obac",
                "--scenario",
                "dynamic",
                "--ticks",
                "3000",
            ],
            5000.0,
        ),
        (
            "described",
            vec!["--config", described.to_str().unwrap(), "--ticks", "3000"],
            1000.0,
        ),
    ];
    for (rig, flags, rate_hz) in cases {
        let name = loop_name(&format!("plan-{rig}"));
        let mut flags = flags.clone();
        flags.extend(["--loop", &name]);
        let hand = dir.join(format!("{rig}-by-hand.mcap"));
        by_hand(&flags, &hand);
        let up_dir = dir.join(format!("{rig}-up"));
        let mut args = vec![
            "up",
            "--plant",
            "sim",
            "--quiet",
            "--out",
            up_dir.to_str().unwrap(),
        ];
        args.extend(&flags);
        hil_ok(&args);
        let rec = recording(&hand);
        let loop_meta = &rec.metadata["hil.loop"];
        assert_eq!(
            loop_meta["rate_hz"].parse::<f64>().unwrap(),
            rate_hz,
            "{rig}"
        );
        let times = &rec.channel("sensor").unwrap().log_times_ns;
        let dt_ns = (1e9 / rate_hz).round() as u64;
        assert_eq!(times[1] - times[0], dt_ns, "{rig}: samples 1/rate apart");
        let by_hand = std::fs::read(&hand).unwrap();
        let by_up = std::fs::read(up_dir.join("run.mcap")).unwrap();
        assert!(
            by_hand == by_up,
            "{rig}: the processes started by hand and hil up recorded different loops"
        );
    }
}

/// A workspace crate: its directory and its dependencies on other workspace crates.
struct Member {
    dir: String,
    deps: BTreeSet<String>,
}

/// The workspace's crates, from the manifests.
fn crate_graph() -> BTreeMap<String, Member> {
    let read = |path: &str| -> toml::Table {
        std::fs::read_to_string(repo_file(path))
            .unwrap()
            .parse()
            .unwrap()
    };
    let workspace = read("Cargo.toml");
    let mut graph = BTreeMap::new();
    for dir in workspace["workspace"]["members"].as_array().unwrap() {
        let dir = dir.as_str().unwrap().to_string();
        let manifest = read(&format!("{dir}/Cargo.toml"));
        let name = manifest["package"]["name"].as_str().unwrap().to_string();
        let deps = manifest
            .get("dependencies")
            .and_then(|d| d.as_table())
            .map(|d| {
                d.keys()
                    .filter(|k| k.starts_with("hil-"))
                    .cloned()
                    .collect()
            })
            .unwrap_or_default();
        graph.insert(name, Member { dir, deps });
    }
    graph
}

/// Every crate `name` links, directly or not.
fn closure(graph: &BTreeMap<String, Member>, name: &str) -> BTreeSet<String> {
    let mut seen = BTreeSet::new();
    let mut todo = vec![name.to_string()];
    while let Some(next) = todo.pop() {
        for dep in graph.get(&next).map(|m| &m.deps).into_iter().flatten() {
            if seen.insert(dep.clone()) {
                todo.push(dep.clone());
            }
        }
    }
    seen
}

/// The layering as absences: the rig knows nothing of simulation or control laws; controllers
/// and simulation do not know each other; no process of the loop's side links the simulation
/// but the plant; the drive link is protocol only; only the viewer bridge links Rerun.
#[test]
fn the_crate_graph_keeps_the_layers_apart() {
    let graph = crate_graph();
    let links = |name: &str| closure(&graph, name);
    let rig = links("hil-rig");
    assert!(
        rig.iter()
            .all(|d| d == "hil-contract" || d == "hil-control"),
        "hil-rig links {rig:?}"
    );
    assert!(!links("hil-controllers").contains("hil-sim"));
    assert!(!links("hil-sim").contains("hil-controllers"));
    for process in [
        "hil-ctrl",
        "hil-refgen",
        "hil-logger",
        "hil-recording",
        "hil-viewer-bridge",
        "hil-drive-bridge",
        "hil-plan",
        "hil-runtime",
    ] {
        let deps = links(process);
        assert!(
            !deps.contains("hil-sim") && !deps.contains("hil-loop"),
            "{process} links the simulation: {deps:?}"
        );
    }
    assert_eq!(
        links("hil-drive-link"),
        BTreeSet::from(["hil-contract".to_string(), "hil-transport".to_string()]),
        "the drive link is protocol only"
    );
    // What lies in shared memory knows nothing above it; the transport knows only that; the
    // plan sits above both, the runtime above the plan.
    assert!(
        links("hil-contract").is_empty(),
        "{:?}",
        links("hil-contract")
    );
    assert_eq!(
        links("hil-transport"),
        BTreeSet::from(["hil-contract".to_string()])
    );
    assert!(!links("hil-plan").contains("hil-runtime"));
    assert!(links("hil-runtime").contains("hil-plan"));
    // The command's first build is the loop's: the bench and the lab's plots stay out of it.
    for heavy in [
        "hil-bench",
        "hil-lab",
        "hil-figures",
        "hil-ident",
        "hil-studies",
    ] {
        assert!(!links("hil").contains(heavy), "hil links {heavy}");
    }
    assert!(links("hil-plant").contains("hil-sim"));
    assert!(links("hil-drive-emu").contains("hil-sim"));
    // Rerun is heavy: one crate links it.
    for (name, member) in &graph {
        let manifest =
            std::fs::read_to_string(repo_file(&format!("{}/Cargo.toml", member.dir))).unwrap();
        assert_eq!(
            manifest.contains("rerun"),
            name == "hil-viewer-bridge",
            "{name}"
        );
    }
}
