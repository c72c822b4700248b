//! Writes `hil_node.pc` beside the library (`<target>/<profile>/pkgconfig/`), so that a C build
//! finds the header and the library with `pkg-config --cflags --libs hil_node` once
//! `PKG_CONFIG_PATH` names that directory.

use std::path::PathBuf;

fn main() {
    println!("cargo::rerun-if-changed=build.rs");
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
    let include = PathBuf::from(manifest).join("include");
    let dir = profile.join("pkgconfig");
    let pc = format!(
        "libdir={}\nincludedir={}\n\nName: hil_node\nDescription: A controller of the user's in a hil loop\n\
         Version: {}\nCflags: -I${{includedir}}\nLibs: -L${{libdir}} -Wl,-rpath,${{libdir}} -lhil_node\n",
        profile.display(),
        include.display(),
        std::env::var("CARGO_PKG_VERSION").unwrap_or_default()
    );
    if std::fs::create_dir_all(&dir).is_ok() {
        let _ = std::fs::write(dir.join("hil_node.pc"), pc);
    }
}
