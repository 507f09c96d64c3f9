#[global_allocator]
static GLOBAL: mimalloc::MiMalloc = mimalloc::MiMalloc;
fn main() {
    let n: u32 = std::env::args().nth(1).and_then(|a| a.parse().ok()).unwrap_or(2000);
    let ups = sumo_llm_rl::bench::dqn_updates_per_s(n).unwrap();
    println!("{ups:.0} updates/s");
}
