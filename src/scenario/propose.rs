//! `scenario init`: an ego file proposed from a network and its demand, each choice with the
//! reason for it. The main road is the route most of the demand drives; an on-ramp is an edge
//! joining it where one of its lanes ends (an acceleration lane); the start sits where traffic
//! has built up behind the ego, the goal past the merge, the target speeds within the road's
//! limit. Pure: the network and the demand in, the proposal out.

use super::demand::Demand;
use super::{
    route_limit, EgoFile, EgoSection, EgoStart, EpisodeSection, Goal, MergeSection, NetInfo,
    SpeedsSection,
};

/// The shipped nets' target speeds, m/s, and the same as fractions of their 30 m/s top.
pub const PAPER_TARGETS: [f64; 3] = [20.0, 25.0, 30.0];
pub const PAPER_FRACTIONS: [f64; 3] = [2.0 / 3.0, 5.0 / 6.0, 1.0];

/// How far before the merge zone the main start is, metres (the shipped merge net's 200).
const BEFORE_MERGE_M: f64 = 200.0;
/// Where the start is without a merge: this share of the route, at most `MAX_START_M` in.
const START_SHARE: f64 = 0.3;
const MAX_START_M: f64 = 800.0;

/// An ego file and why it says what it says.
#[derive(Debug, Clone, PartialEq)]
pub struct Proposal {
    pub ego: EgoFile,
    pub reasons: Vec<String>,
}

/// An on-ramp joining the main route at `route[at]`.
#[derive(Debug, Clone, PartialEq)]
struct Merge {
    at: usize,
    ramp: String,
    acceleration_lanes: Vec<String>,
}

/// Proposes an ego file for a vehicle of class `vclass`.
pub fn propose(net: &NetInfo, demand: &Demand, vclass: &str) -> Result<Proposal, String> {
    let mut reasons = Vec::new();
    let (route, rate) = main_route(net, demand)?;
    reasons.push(format!(
        "main road: {} ({rate:.0} vehicles/h in the first hour, the most of any route)",
        route.join(" -> ")
    ));
    let merge = find_merge(net, &route);
    let lens: Vec<f64> = route.iter().map(|e| net.edges[e].length).collect();
    let offset = |i: usize| lens[..i].iter().sum::<f64>();
    let target = match &merge {
        Some(m) => (offset(m.at) - BEFORE_MERGE_M).max(0.25 * offset(m.at)),
        None => (START_SHARE * offset(route.len())).min(MAX_START_M),
    };
    let (k, pos) = locate(&lens, target);
    let trimmed: Vec<String> = route[k..].to_vec();
    let limit = route_limit(net, &trimmed);
    let (targets, speeds) = speeds_for(limit, &mut reasons);
    let lane = start_lane(net, &trimmed[0], vclass, merge.is_some())
        .ok_or_else(|| format!("edge {:?} has no lane open to {vclass}", trimmed[0]))?;
    let depart_speed = floor_tenth(targets[1].min(net.edges[&trimmed[0]].speed_or(targets[1])));
    reasons.push(format!(
        "start: lane {lane} of {:?} at {pos:.0} m, {:.0} m down the main road{}",
        trimmed[0],
        offset(k) + pos,
        match &merge {
            Some(_) => format!(", {BEFORE_MERGE_M:.0} m before the merge zone"),
            None => format!(
                " ({:.0} % of it, traffic builds up behind)",
                START_SHARE * 100.0
            ),
        }
    ));
    let goal = merge.as_ref().and_then(|m| goal_after(net, &route, m));
    let episode = episode_for(&route, &lens, (k, pos), goal, &targets, limit, &mut reasons);
    let ramp = merge
        .as_ref()
        .map(|m| ramp_start(net, &route, m, &targets, vclass));
    if let (Some(m), Some(g)) = (&merge, &episode.goal) {
        reasons.push(format!(
            "merge: {:?} joins at {:?}, acceleration lane(s) {:?}; goal {:.0} m into {:?}, \
             past the end of the acceleration lane; ramp start on {:?}",
            m.ramp, route[m.at], m.acceleration_lanes, g.pos, g.edge, m.ramp
        ));
    }
    let ego = EgoFile {
        ego: EgoSection {
            route: trimmed,
            depart_lane: lane,
            depart_pos: pos.round(),
            depart_speed,
            ramp,
        },
        episode,
        merge: merge.map(|m| MergeSection {
            acceleration_lanes: m.acceleration_lanes,
            ramp_edges: vec![m.ramp],
        }),
        speeds,
    };
    Ok(Proposal { ego, reasons })
}

/// The episode: long enough for the road ahead of the start (`k`, `pos` on `route`) or to the
/// goal, after a warm-up in which traffic fills the main road.
fn episode_for(
    route: &[String],
    lens: &[f64],
    (k, pos): (usize, f64),
    goal: Option<Goal>,
    targets: &[f64],
    limit: f64,
    reasons: &mut Vec<String>,
) -> EpisodeSection {
    let offset = |i: usize| lens[..i].iter().sum::<f64>();
    let end = match &goal {
        Some(g) => {
            let at = route
                .iter()
                .position(|e| *e == g.edge)
                .unwrap_or(route.len());
            offset(at) + g.pos
        }
        None => offset(route.len()),
    };
    let driven = end - offset(k) - pos;
    let duration_s = duration(driven, targets, goal.is_some());
    let warmup_s =
        round_up(1.5 * offset(route.len()) / (0.8 * limit.max(1.0)), 10.0).clamp(60.0, 600.0);
    reasons.push(format!(
        "episode: {duration_s:.0} s for {driven:.0} m{}; warm-up {warmup_s:.0} s, the time \
         traffic needs to fill the main road at 80 % of its limit, times 1.5",
        if goal.is_some() {
            " to the goal"
        } else {
            " of road ahead"
        }
    ));
    EpisodeSection {
        duration_s,
        warmup_s,
        goal,
    }
}

impl super::EdgeInfo {
    /// Its speed limit, or `fallback` where the net states none.
    fn speed_or(&self, fallback: f64) -> f64 {
        if self.speed > 0.0 {
            self.speed
        } else {
            fallback
        }
    }
}

/// The route (of edges all in the network) the demand's first hour sends most vehicles along,
/// ties to the longer.
fn main_route(net: &NetInfo, demand: &Demand) -> Result<(Vec<String>, f64), String> {
    let mut by_route: Vec<(Vec<String>, f64)> = Vec::new();
    for s in &demand.streams {
        if s.edges.is_empty() || !s.edges.iter().all(|e| net.edges.contains_key(e)) {
            continue;
        }
        let n = s.departures_in(0.0, 3600.0);
        match by_route.iter_mut().find(|(r, _)| *r == s.edges) {
            Some((_, total)) => *total += n,
            None => by_route.push((s.edges.clone(), n)),
        }
    }
    let length = |r: &[String]| r.iter().map(|e| net.edges[e].length).sum::<f64>();
    by_route
        .into_iter()
        .filter(|(_, n)| *n > 0.0)
        .max_by(|a, b| {
            a.1.total_cmp(&b.1)
                .then(length(&a.0).total_cmp(&length(&b.0)))
                .then(b.0.cmp(&a.0))
        })
        .ok_or_else(|| {
            "the route files depart no vehicle in the first hour onto edges of the network; \
             scenario init needs the scenario's demand (flows, vehicles or trips)"
                .to_owned()
        })
}

/// The first edge of `route` (not its first) that another edge joins and on which a lane ends.
fn find_merge(net: &NetInfo, route: &[String]) -> Option<Merge> {
    (1..route.len().saturating_sub(1)).find_map(|at| {
        let e = &route[at];
        let mut ramps: Vec<&String> = net
            .connections
            .iter()
            .filter(|(from, to)| to == e && *from != route[at - 1] && !route.contains(from))
            .filter(|(from, _)| net.edges.contains_key(from))
            .map(|(from, _)| from)
            .collect();
        ramps.sort();
        let ending: Vec<String> = (0..net.edges[e].lanes)
            .filter(|l| !net.continuing_lanes.contains(&(e.clone(), *l)))
            .map(|l| format!("{e}_{l}"))
            .collect();
        (!ending.is_empty())
            .then(|| ramps.first())
            .flatten()
            .map(|r| Merge {
                at,
                ramp: (*r).clone(),
                acceleration_lanes: ending,
            })
    })
}

/// The route edge holding `target` metres, and the position on it (inside it by a metre).
fn locate(lens: &[f64], target: f64) -> (usize, f64) {
    let mut walked = 0.0;
    for (i, l) in lens.iter().enumerate() {
        if target < walked + l || i + 1 == lens.len() {
            return (i, (target - walked).clamp(0.0, (l - 1.0).max(0.0)));
        }
        walked += l;
    }
    (0, 0.0)
}

/// The shipped targets where the road allows 30 m/s; fractions of its limit otherwise.
fn speeds_for(limit: f64, reasons: &mut Vec<String>) -> (Vec<f64>, Option<SpeedsSection>) {
    if limit <= 0.0 || limit >= PAPER_TARGETS[2] - 1e-9 {
        reasons.push(format!(
            "target speeds: the default 20 / 25 / 30 m/s (the road's limit: {})",
            if limit > 0.0 {
                format!("{limit:.1} m/s")
            } else {
                "none stated".into()
            }
        ));
        return (PAPER_TARGETS.to_vec(), None);
    }
    let fr: Vec<f64> = PAPER_FRACTIONS
        .iter()
        .map(|f| (f * 1000.0).round() / 1000.0)
        .collect();
    let t: Vec<f64> = fr.iter().map(|f| f * limit).collect();
    reasons.push(format!(
        "target speeds: {:.1} / {:.1} / {:.1} m/s, the shipped nets' 2/3, 5/6 and all of the \
         road's limit ({limit:.1} m/s, below their 30)",
        t[0], t[1], t[2]
    ));
    (
        t,
        Some(SpeedsSection {
            target: None,
            of_limit: Some(fr),
        }),
    )
}

/// The rightmost lane open to the class where a merge follows (it meets the merging traffic),
/// else the middle one of those open.
fn start_lane(net: &NetInfo, edge: &str, vclass: &str, merge: bool) -> Option<u32> {
    let open: Vec<u32> = (0..net.edges.get(edge)?.lanes)
        .filter(|l| net.usable(edge, *l as i32, vclass))
        .collect();
    let i = if merge {
        0
    } else {
        (open.len().saturating_sub(1)) / 2
    };
    open.get(i).copied()
}

/// The goal: 75 m into the edge after the merge zone (less on a short one).
fn goal_after(net: &NetInfo, route: &[String], m: &Merge) -> Option<Goal> {
    let edge = route.get(m.at + 1)?;
    let len = net.edges[edge].length;
    Some(Goal {
        edge: edge.clone(),
        pos: (75.0_f64).min(0.5 * len).round(),
    })
}

/// An episode long enough to drive `metres` at 2/3 of the middle target (to a goal), or to
/// drive them at the top target with a quarter (at most 400 m) to spare; 10-60 s, in 5 s.
fn duration(metres: f64, targets: &[f64], goal: bool) -> f64 {
    let s = if goal {
        1.5 * metres / targets[1]
    } else {
        (metres - (0.25 * metres).min(400.0)) / targets[targets.len() - 1]
    };
    round_up(s, 5.0).clamp(10.0, 60.0)
}

/// The ramp start: on the ramp edge, up to 250 m before it joins, then the main road.
fn ramp_start(
    net: &NetInfo,
    route: &[String],
    m: &Merge,
    targets: &[f64],
    vclass: &str,
) -> EgoStart {
    let r = &net.edges[&m.ramp];
    let mut rest = vec![m.ramp.clone()];
    rest.extend(route[m.at..].iter().cloned());
    EgoStart {
        route: rest,
        depart_lane: start_lane(net, &m.ramp, vclass, true).unwrap_or(0),
        depart_pos: (r.length - 250.0).max(0.0).round(),
        depart_speed: floor_tenth(targets[1].min(r.speed_or(targets[1]))),
    }
}

fn round_up(x: f64, step: f64) -> f64 {
    (x / step).ceil() * step
}

fn floor_tenth(x: f64) -> f64 {
    (x * 10.0).floor() / 10.0
}

/// The proposal as the TOML file `scenario init` writes: the reasons as comments on top.
pub fn render(p: &Proposal, source: &str) -> Result<String, toml::ser::Error> {
    let mut out = format!("# Ego file for {source}, proposed by `sumo-llm-rl scenario init`.\n");
    for r in &p.reasons {
        out.push_str(&format!("# {r}\n"));
    }
    out.push_str("# SUMO lane index 0 is the rightmost lane. Schema: docs/scenarios.md\n\n");
    out.push_str(&toml::to_string(&p.ego)?);
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scenario::EdgeInfo;

    fn edge(lanes: u32, length: f64, speed: f64) -> EdgeInfo {
        EdgeInfo {
            lanes,
            length,
            speed,
            width: 3.2,
            from: String::new(),
            to: String::new(),
            lane_access: Vec::new(),
        }
    }

    #[test]
    fn locate_walks_the_route() {
        assert_eq!(locate(&[100.0, 200.0], 150.0), (1, 50.0));
        assert_eq!(locate(&[100.0, 200.0], 40.0), (0, 40.0));
        assert_eq!(locate(&[100.0, 200.0], 900.0), (1, 199.0));
    }

    #[test]
    fn a_slow_road_gets_fractions_of_its_limit() {
        let mut r = Vec::new();
        let (t, s) = speeds_for(13.89, &mut r);
        assert!(
            (t[2] - 13.89).abs() < 1e-9 && (t[0] - 0.667 * 13.89).abs() < 1e-9,
            "{t:?}"
        );
        assert_eq!(s.unwrap().of_limit.unwrap(), [0.667, 0.833, 1.0]);
        let (t, s) = speeds_for(36.1, &mut r);
        assert_eq!((t, s), (PAPER_TARGETS.to_vec(), None));
    }

    #[test]
    fn the_merge_is_where_a_ramp_joins_and_a_lane_ends() {
        let mut net = NetInfo::default();
        for (id, e) in [
            ("in", edge(2, 800.0, 33.3)),
            ("acc", edge(3, 200.0, 33.3)),
            ("out", edge(2, 400.0, 33.3)),
            ("ramp", edge(1, 300.0, 22.2)),
        ] {
            net.edges.insert(id.into(), e);
        }
        for (a, b) in [("in", "acc"), ("acc", "out"), ("ramp", "acc")] {
            net.connections.insert((a.into(), b.into()));
        }
        for (e, l) in [("in", 0), ("in", 1), ("acc", 1), ("acc", 2), ("ramp", 0)] {
            net.continuing_lanes.insert((e.into(), l));
        }
        let route: Vec<String> = ["in", "acc", "out"].map(String::from).to_vec();
        let m = find_merge(&net, &route).unwrap();
        assert_eq!((m.at, m.ramp.as_str()), (1, "ramp"));
        assert_eq!(m.acceleration_lanes, ["acc_0"]);
    }
}
