//! Installs the C ABI's header and `hil_node.pc` beside the library (`<target>/<profile>/
//! include/hil_node.h`, `<target>/<profile>/pkgconfig/`), so that a C build finds both with
//! `pkg-config --cflags --libs hil_node` once `PKG_CONFIG_PATH` names that directory. The
//! header is copied, not referred to in the source tree: a build directory shared by two
//! checkouts then holds a library and a header of the same build.

use std::path::PathBuf;

fn main() {
    println!("cargo::rerun-if-changed=build.rs");
    // The library changes with the source; the header beside it must too.
    println!("cargo::rerun-if-changed=src/lib.rs");
    println!("cargo::rerun-if-changed=include/hil_node.h");
    let (Some(out), Some(manifest)) = (
        std::env::var_os("OUT_DIR"),
        std::env::var_os("CARGO_MANIFEST_DIR"),
    ) else {
        return;
    };
    // OUT_DIR is <target>/<profile>/build/<package>-<hash>/out: the library lands in <profile>.
    let Some(profile) = PathBuf::from(out).ancestors().nth(3).map(PathBuf::from) else {
        return;
    };
    let include = profile.join("include");
    let header = PathBuf::from(manifest).join("include/hil_node.h");
    if std::fs::create_dir_all(&include).is_err()
        || std::fs::copy(&header, include.join("hil_node.h")).is_err()
    {
        println!(
            "cargo::warning=cannot install {} into {}",
            header.display(),
            include.display()
        );
        return;
    }
    let dir = profile.join("pkgconfig");
    let pc = format!(
        "libdir={}\nincludedir={}\n\nName: hil_node\nDescription: A program of the user's in a hil loop\n\
         Version: {}\nCflags: -I${{includedir}}\nLibs: -L${{libdir}} -Wl,-rpath,${{libdir}} -lhil_node\n",
        profile.display(),
        include.display(),
        std::env::var("CARGO_PKG_VERSION").unwrap_or_default()
    );
    if std::fs::create_dir_all(&dir).is_ok() {
        let _ = std::fs::write(dir.join("hil_node.pc"), pc);
    }
}
