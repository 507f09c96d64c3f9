#[global_allocator]
static GLOBAL: mimalloc::MiMalloc = mimalloc::MiMalloc;
use sumo_llm_rl::env::{Env, EnvConfig, StartKind};
fn main() {
    let root = std::path::PathBuf::from(".");
    let sumo = sumo_llm_rl::provision::pinned(&root).unwrap();
    let s = sumo_llm_rl::scenario::Scenario::load("highway", &root).unwrap();
    let b = if std::env::args().nth(1).as_deref() == Some("traci") { sumo_llm_rl::sim::Backend::Traci } else { sumo_llm_rl::sim::Backend::Libsumo };
    let sim = sumo_llm_rl::sim::start(b, &sumo, &s.sumocfg, 0, false).unwrap();
    let mut env = Env::new(sim, s, EnvConfig::default(), StartKind::Main).unwrap();
    env.reset(0).unwrap();
    let cfg = sumo_llm_rl::agent::dqn::DqnConfig { learning_starts: 64, ..Default::default() };
    let mut dqn = sumo_llm_rl::agent::dqn::Dqn::new(cfg).unwrap();
    let mut adapter = sumo_llm_rl::agent::train::EnvAdapter::new(&mut env, 0);
    let t = std::time::Instant::now();
    sumo_llm_rl::agent::train::train(&mut dqn, &mut adapter, 1500, None, &indicatif::ProgressBar::hidden()).unwrap();
    println!("{:.1} policy steps/s", 1500.0 / t.elapsed().as_secs_f64());
}
