#[global_allocator]
static GLOBAL: mimalloc::MiMalloc = mimalloc::MiMalloc;
use sumo_llm_rl::agent::Policy;
use sumo_llm_rl::env::{Env, EnvConfig, StartKind};
fn main() {
    let root = std::path::PathBuf::from(".");
    let sumo = sumo_llm_rl::provision::pinned(&root).unwrap();
    let s = sumo_llm_rl::scenario::Scenario::load("highway", &root).unwrap();
    let sim = sumo_llm_rl::sim::start(sumo_llm_rl::sim::Backend::Libsumo, &sumo, &s.sumocfg, 0, false).unwrap();
    let mut env = Env::new(sim, s, EnvConfig::default(), StartKind::Main).unwrap();
    let mut obs = env.reset(0).unwrap().observation;
    let mut p = sumo_llm_rl::agent::RandomPolicy::new(0);
    let t = std::time::Instant::now();
    let mut secs = 0.0;
    let mut n = 0;
    while env.sim_mut().time() < 650.0 {
        let a = if std::env::args().nth(1).as_deref() == Some("idle") { sumo_llm_rl::env::Action::Idle } else { p.act(&obs).unwrap() };
        let t1 = std::time::Instant::now();
        let o = env.step(a).unwrap();
        secs += t1.elapsed().as_secs_f64();
        n += 1;
        obs = o.observation;
        if o.done.is_some() { obs = env.reset_continue().unwrap().observation; }
    }
    let _ = &mut p; println!("{n} steps, {:.2} s stepping, {:.2} s total", secs, t.elapsed().as_secs_f64());
}
