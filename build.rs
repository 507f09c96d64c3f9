//! With the `libsumo` feature, the binary embeds Python: record where its shared library is
//! (an rpath), so the binary runs without LD_LIBRARY_PATH on interpreters outside the system
//! paths (pyenv, conda, uv).

fn main() {
    println!("cargo:rerun-if-changed=build.rs");
    #[cfg(feature = "libsumo")]
    {
        let cfg = pyo3_build_config::get();
        if let Some(dir) = &cfg.lib_dir {
            println!("cargo:rustc-link-arg=-Wl,-rpath,{dir}");
        }
    }
}
