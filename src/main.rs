//! The `sumo-llm-rl` binary: parses flags and hands over to [`sumo_llm_rl::cli`].

/// mimalloc keeps freed memory for reuse: with the system allocator every large tensor of a
/// gradient step was a fresh mmap, and page faults cost more than the arithmetic.
#[cfg(feature = "mimalloc")]
#[global_allocator]
static GLOBAL: mimalloc::MiMalloc = mimalloc::MiMalloc;

fn main() -> std::process::ExitCode {
    sumo_llm_rl::cli::main()
}
