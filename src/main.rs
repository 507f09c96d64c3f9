//! The `sumo-llm-rl` binary: parses flags and hands over to [`sumo_llm_rl::cli`].

fn main() -> std::process::ExitCode {
    sumo_llm_rl::cli::main()
}
