//! A scenario's background demand as its route files state it: every `<flow>`, `<vehicle>` and
//! `<trip>`, the edges it drives and when it departs, so that `scenario init` can tell the main
//! road from a ramp and `scenario check` can say whether the demand lasts the training. Pure:
//! XML text and the network in, departure streams out.

use std::collections::{HashMap, HashSet, VecDeque};
use std::path::Path;

use super::{NetInfo, Result, ScenarioError};

/// SUMO's end of a flow's departures where it names neither `end` nor `number`: 24 hours.
pub const FLOW_DEFAULT_END_S: f64 = 86_400.0;

/// One source of departures: a flow over `[begin, end)` at `per_hour`, or a single vehicle or
/// trip (`begin == end`, `per_hour` 0, `count` 1).
#[derive(Debug, Clone, PartialEq)]
pub struct Stream {
    pub id: String,
    /// The edges it drives, in order (from/to trips routed over the network's connections).
    pub edges: Vec<String>,
    pub begin: f64,
    pub end: f64,
    pub per_hour: f64,
    /// Vehicles it departs in all.
    pub count: f64,
}

impl Stream {
    /// Vehicles it departs in `[t0, t1)`.
    pub fn departures_in(&self, t0: f64, t1: f64) -> f64 {
        if self.begin == self.end {
            return f64::from(u8::from((t0..t1).contains(&self.begin)));
        }
        let overlap = (t1.min(self.end) - t0.max(self.begin)).max(0.0);
        self.count * overlap / (self.end - self.begin)
    }
}

/// Everything the route files depart.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Demand {
    pub streams: Vec<Stream>,
}

impl Demand {
    /// Reads the flows, vehicles and trips of `files`.
    pub fn read(files: &[impl AsRef<Path>], net: &NetInfo) -> Result<Demand> {
        let mut demand = Demand::default();
        for f in files {
            let path = f.as_ref();
            let text = std::fs::read_to_string(path).map_err(|error| ScenarioError::Read {
                path: path.to_path_buf(),
                error,
            })?;
            demand
                .streams
                .extend(parse(&text, net).map_err(|detail| ScenarioError::Xml {
                    path: path.to_path_buf(),
                    detail,
                })?);
        }
        Ok(demand)
    }

    /// Vehicles per hour departing in each `bin_s`-long bin of `[0, horizon_s)` onto a route
    /// that uses one of `edges` (all routes where `edges` is empty).
    pub fn per_hour(&self, horizon_s: f64, bin_s: f64, edges: &[String]) -> Vec<(f64, f64)> {
        let mut out = Vec::new();
        let mut t = 0.0;
        while t < horizon_s {
            let t1 = (t + bin_s).min(horizon_s);
            let n: f64 = self
                .streams
                .iter()
                .filter(|s| edges.is_empty() || s.edges.iter().any(|e| edges.contains(e)))
                .map(|s| s.departures_in(t, t1))
                .sum();
            out.push((t, n * 3600.0 / (t1 - t)));
            t = t1;
        }
        out
    }

    /// When the last departure onto one of `edges` happens (`None`: never).
    pub fn last_departure(&self, edges: &[String]) -> Option<f64> {
        self.streams
            .iter()
            .filter(|s| s.edges.iter().any(|e| edges.contains(e)))
            .map(|s| s.end)
            .reduce(f64::max)
    }

    /// Vehicles per hour over the first hour, per edge, summed over the streams that drive it.
    pub fn edge_rates(&self) -> HashMap<String, f64> {
        let mut rates = HashMap::new();
        for s in &self.streams {
            let n = s.departures_in(0.0, 3600.0);
            for e in &s.edges {
                *rates.entry(e.clone()).or_insert(0.0) += n;
            }
        }
        rates
    }
}

fn parse(text: &str, net: &NetInfo) -> std::result::Result<Vec<Stream>, String> {
    let doc = roxmltree::Document::parse(text).map_err(|e| e.to_string())?;
    let routes: HashMap<&str, Vec<String>> = doc
        .descendants()
        .filter(|n| n.has_tag_name("route"))
        .filter_map(|r| Some((r.attribute("id")?, split_edges(r.attribute("edges")?))))
        .collect();
    // A routeDistribution's id names its first route.
    let mut dists: HashMap<&str, Vec<String>> = HashMap::new();
    for d in doc
        .descendants()
        .filter(|n| n.has_tag_name("routeDistribution"))
    {
        if let (Some(id), Some(first)) = (
            d.attribute("id"),
            d.children()
                .find(|c| c.has_tag_name("route"))
                .and_then(|r| r.attribute("edges").map(split_edges)),
        ) {
            dists.insert(id, first);
        }
    }
    let mut out = Vec::new();
    for n in doc.descendants().filter(roxmltree::Node::is_element) {
        let tag = n.tag_name().name();
        if !matches!(tag, "flow" | "vehicle" | "trip") {
            continue;
        }
        let edges = edges_of(n, &routes, &dists, net);
        if edges.is_empty() {
            continue;
        }
        let id = n.attribute("id").unwrap_or_default().to_owned();
        out.push(if tag == "flow" {
            flow(n, id, edges)?
        } else {
            let depart = time(n.attribute("depart").unwrap_or("0"));
            Stream {
                id,
                edges,
                begin: depart,
                end: depart,
                per_hour: 0.0,
                count: 1.0,
            }
        });
    }
    Ok(out)
}

fn split_edges(s: &str) -> Vec<String> {
    s.split_whitespace().map(str::to_owned).collect()
}

/// SUMO times are seconds, possibly `triggered`/`now` and the like, which count as 0.
fn time(s: &str) -> f64 {
    s.trim().parse::<f64>().unwrap_or(0.0)
}

/// A vehicle's edges: its `route` attribute (a route or distribution id, or an embedded
/// `<route>`), else `from`, `via` and `to` routed over the network's connections.
fn edges_of(
    n: roxmltree::Node,
    routes: &HashMap<&str, Vec<String>>,
    dists: &HashMap<&str, Vec<String>>,
    net: &NetInfo,
) -> Vec<String> {
    if let Some(r) = n.attribute("route") {
        return routes
            .get(r)
            .or_else(|| dists.get(r))
            .cloned()
            .unwrap_or_default();
    }
    if let Some(e) = n
        .children()
        .find(|c| c.has_tag_name("route"))
        .and_then(|r| r.attribute("edges"))
    {
        return split_edges(e);
    }
    let (Some(from), Some(to)) = (n.attribute("from"), n.attribute("to")) else {
        return Vec::new();
    };
    let mut stops = vec![from.to_owned()];
    stops.extend(n.attribute("via").map(split_edges).unwrap_or_default());
    stops.push(to.to_owned());
    let mut edges = vec![from.to_owned()];
    for w in stops.windows(2) {
        match shortest_path(net, &w[0], &w[1]) {
            Some(p) => edges.extend(p.into_iter().skip(1)),
            None => return Vec::new(),
        }
    }
    edges
}

/// The fewest-edges path from `from` to `to` over edge-to-edge connections.
pub fn shortest_path(net: &NetInfo, from: &str, to: &str) -> Option<Vec<String>> {
    let mut next: HashMap<&str, Vec<&str>> = HashMap::new();
    for (a, b) in &net.connections {
        next.entry(a.as_str()).or_default().push(b.as_str());
    }
    let mut came: HashMap<&str, &str> = HashMap::new();
    let mut seen: HashSet<&str> = HashSet::from([from]);
    let mut queue = VecDeque::from([from]);
    while let Some(e) = queue.pop_front() {
        if e == to {
            let mut path = vec![to.to_owned()];
            let mut at = to;
            while let Some(p) = came.get(at) {
                path.push((*p).to_owned());
                at = p;
            }
            path.reverse();
            return Some(path);
        }
        let mut succ = next.get(e).cloned().unwrap_or_default();
        succ.sort_unstable();
        for s in succ {
            if seen.insert(s) {
                came.insert(s, e);
                queue.push_back(s);
            }
        }
    }
    None
}

/// A `<flow>`'s departures: `vehsPerHour`, `period` (also `exp(rate)`), `probability` (per
/// second) or `number` over `[begin, end)`.
fn flow(n: roxmltree::Node, id: String, edges: Vec<String>) -> std::result::Result<Stream, String> {
    let begin = time(n.attribute("begin").unwrap_or("0"));
    let number = n
        .attribute("number")
        .and_then(|v| v.trim().parse::<f64>().ok());
    let num = |a: &str| n.attribute(a).and_then(|v| v.trim().parse::<f64>().ok());
    let period = n.attribute("period").and_then(|p| {
        let p = p.trim();
        match p.strip_prefix("exp(").and_then(|r| r.strip_suffix(')')) {
            Some(rate) => rate.trim().parse::<f64>().ok().map(|r| 1.0 / r),
            None => p.parse::<f64>().ok(),
        }
    });
    let per_hour = num("vehsPerHour")
        .or_else(|| period.filter(|p| *p > 0.0).map(|p| 3600.0 / p))
        .or_else(|| num("probability").map(|p| p * 3600.0));
    let end = match (n.attribute("end").map(time), number, per_hour) {
        (Some(e), _, _) => e,
        // `number` with a rate: departures stop once `number` have left.
        (None, Some(k), Some(r)) if r > 0.0 => begin + k * 3600.0 / r,
        _ => FLOW_DEFAULT_END_S,
    };
    if end <= begin {
        return Ok(Stream {
            id,
            edges,
            begin,
            end: begin,
            per_hour: 0.0,
            count: 0.0,
        });
    }
    let (per_hour, count) = match (per_hour, number) {
        (Some(r), Some(k)) => (r, k.min(r * (end - begin) / 3600.0)),
        (Some(r), None) => (r, r * (end - begin) / 3600.0),
        (None, Some(k)) => (k * 3600.0 / (end - begin), k),
        (None, None) => {
            return Err(format!(
                "flow {id:?} names no rate (vehsPerHour, period, probability or number)"
            ))
        }
    };
    Ok(Stream {
        id,
        edges,
        begin,
        end,
        per_hour,
        count,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn net() -> NetInfo {
        let mut n = NetInfo::default();
        for (a, b) in [("a", "b"), ("b", "c"), ("r", "b")] {
            n.connections.insert((a.into(), b.into()));
        }
        n
    }

    #[test]
    fn flows_vehicles_and_trips_with_their_rates() {
        let xml = r#"<routes>
            <route id="main" edges="a b c"/>
            <flow id="f1" route="main" begin="0" end="1800" vehsPerHour="1200"/>
            <flow id="f2" from="r" to="c" begin="0" period="exp(0.1)" number="100"/>
            <flow id="f3" route="main" probability="0.25"/>
            <vehicle id="v" depart="10"><route edges="r b c"/></vehicle>
            <trip id="t" depart="20" from="a" to="c"/>
        </routes>"#;
        let s = parse(xml, &net()).unwrap();
        assert_eq!(s.len(), 5);
        assert_eq!((s[0].end, s[0].count), (1800.0, 600.0));
        assert_eq!(s[1].edges, ["r", "b", "c"]);
        assert!((s[1].per_hour - 360.0).abs() < 1e-9, "{:?}", s[1]);
        assert!((s[1].end - 1000.0).abs() < 1e-9, "100 at 360/h: {:?}", s[1]);
        assert_eq!((s[2].per_hour, s[2].end), (900.0, FLOW_DEFAULT_END_S));
        assert_eq!(s[4].edges, ["a", "b", "c"]);
        let d = Demand { streams: s };
        let bins = d.per_hour(3600.0, 1800.0, &["a".into()]);
        // f1 1200/h, f3 900/h, the trip (once in the first half hour: 2/h).
        assert!((bins[0].1 - 2102.0).abs() < 1e-9, "{bins:?}");
        assert!((bins[1].1 - 900.0).abs() < 1e-9, "{bins:?}");
        assert_eq!(d.last_departure(&["r".into()]), Some(1000.0));
    }

    #[test]
    fn a_flow_without_a_rate_is_named() {
        let err = parse(r#"<routes><flow id="x" route="q" /></routes>"#, &net());
        assert!(err.unwrap().is_empty(), "unknown route: skipped");
        let mut n = net();
        n.connections.insert(("a".into(), "c".into()));
        let err = parse(r#"<routes><flow id="x" from="a" to="c"/></routes>"#, &n).unwrap_err();
        assert!(
            err.contains("\"x\"") && err.contains("vehsPerHour"),
            "{err}"
        );
    }
}
