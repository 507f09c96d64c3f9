//! Scenarios: a `.sumocfg`, the network it loads, and the ego's start and episode settings
//! from the `<name>.ego.toml` beside it (or in `configs/`). Everything is checked against the
//! network at load time, so a typo in an edge name fails here, naming the file and the field.
//! Also rebuilds the committed `.net.xml` files from their plain-XML sources. Its rooms: the
//! ego's vehicle type where a scenario has none ([`ego_type`]) and SUMO's lane permissions
//! ([`permissions`]).

pub mod check;
pub mod demand;
pub mod ego_type;
pub mod osm;
pub mod outputs;
pub mod permissions;
pub mod propose;

use std::collections::{HashMap, HashSet};
use std::fs;
use std::path::{Path, PathBuf};
use std::process::Command;

use serde::{Deserialize, Serialize};

#[derive(Debug, thiserror::Error)]
pub enum ScenarioError {
    #[error(
        "--net {net:?}: no such .sumocfg (looked for {tried}); available in {dir}: {available}"
    )]
    UnknownNet {
        net: String,
        tried: String,
        dir: String,
        available: String,
    },
    #[error("cannot read {path}: {error}")]
    Read {
        path: PathBuf,
        error: std::io::Error,
    },
    #[error("{path}: not valid XML: {detail}")]
    Xml { path: PathBuf, detail: String },
    #[error("{path}: {detail}")]
    Config { path: PathBuf, detail: String },
    #[error("no ego scenario for {sumocfg}: expected {beside} or {in_configs}")]
    MissingEgo {
        sumocfg: PathBuf,
        beside: PathBuf,
        in_configs: PathBuf,
    },
    #[error("{path}: {error}")]
    Toml {
        path: PathBuf,
        error: toml::de::Error,
    },
    #[error("{path}: field `{field}`: {detail}")]
    Invalid {
        path: PathBuf,
        field: String,
        detail: String,
    },
    #[error(transparent)]
    Traffic(Box<crate::traffic::TrafficError>),
    #[error("netconvert failed for {config}: {detail}")]
    Netconvert { config: PathBuf, detail: String },
    #[error("no *.netccfg in {}", dir.display())]
    NoNetconvertConfigs { dir: PathBuf },
    /// Reading or writing a net file, or making the temporary directory, in `what`.
    #[error("{what}")]
    Io {
        what: String,
        #[source]
        error: std::io::Error,
    },
    #[error("out of date (run `cargo run -- nets build`): {}", stale.join(", "))]
    Stale { stale: Vec<String> },
}

type Result<T> = std::result::Result<T, ScenarioError>;

fn default_depart_speed() -> f64 {
    25.0
}

/// Where and how the ego enters.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct EgoStart {
    /// Edges the ego drives, in order; consecutive edges must be connected.
    pub route: Vec<String>,
    /// SUMO lane index on `route[0]` (0 = rightmost).
    pub depart_lane: u32,
    /// Metres along `route[0]`.
    pub depart_pos: f64,
    #[serde(default = "default_depart_speed")]
    pub depart_speed: f64,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct EgoSection {
    pub route: Vec<String>,
    pub depart_lane: u32,
    pub depart_pos: f64,
    #[serde(default = "default_depart_speed")]
    pub depart_speed: f64,
    /// Alternative start on an on-ramp (merge scenarios).
    #[serde(default)]
    pub ramp: Option<EgoStart>,
}

impl EgoSection {
    pub fn main_start(&self) -> EgoStart {
        EgoStart {
            route: self.route.clone(),
            depart_lane: self.depart_lane,
            depart_pos: self.depart_pos,
            depart_speed: self.depart_speed,
        }
    }
}

/// A point on the network (merge: success once the ego passed it).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Goal {
    pub edge: String,
    pub pos: f64,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct EpisodeSection {
    /// Time limit of one episode in simulated seconds.
    pub duration_s: f64,
    /// Simulated seconds of background traffic before the ego enters.
    pub warmup_s: f64,
    #[serde(default)]
    pub goal: Option<Goal>,
}

/// An on-ramp merge: where merging happens and what counts as not having merged.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MergeSection {
    /// Lane ids of acceleration lanes (they end; their vehicles must merge left).
    pub acceleration_lanes: Vec<String>,
    /// Edges of the on-ramp; an ego still on one at the end has failed to merge.
    #[serde(default)]
    pub ramp_edges: Vec<String>,
}

/// The target speeds of FASTER and SLOWER on this scenario, replacing the environment
/// settings' `[actions] target_speeds` (and the reward's and speed score's range with them):
/// absolute, or fractions of the highest speed limit on the ego's route, so that one setting
/// suits a 50 km/h ramp and a 130 km/h motorway alike.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SpeedsSection {
    /// m/s, increasing.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub target: Option<Vec<f64>>,
    /// Fractions of the route's speed limit, increasing.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub of_limit: Option<Vec<f64>>,
}

/// The contents of `<name>.ego.toml`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct EgoFile {
    pub ego: EgoSection,
    pub episode: EpisodeSection,
    /// Present for merge scenarios: selects the merge reward and the `merge_failed` outcome.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub merge: Option<MergeSection>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub speeds: Option<SpeedsSection>,
}

impl EgoFile {
    /// This scenario's target speeds, m/s (`None`: the environment settings' own).
    pub fn target_speeds(&self, net: &NetInfo) -> Option<Vec<f64>> {
        let s = self.speeds.as_ref()?;
        if let Some(t) = &s.target {
            return Some(t.clone());
        }
        let limit = route_limit(net, &self.ego.route);
        s.of_limit
            .as_ref()
            .map(|f| f.iter().map(|x| x * limit).collect())
    }
}

/// The speeds the paper's speed score maps to 0 and 1, m/s (its 20 and 30 m/s targets).
pub const PAPER_SPEED_RANGE: [f64; 2] = [20.0, 30.0];

/// The highest speed limit on `route`, m/s (0 where the net states none).
pub fn route_limit(net: &NetInfo, route: &[String]) -> f64 {
    route
        .iter()
        .filter_map(|e| net.edges.get(e))
        .map(|e| e.speed)
        .fold(0.0, f64::max)
}

/// What the harness needs to know of a network's edges.
#[derive(Debug, Clone, PartialEq)]
pub struct EdgeInfo {
    pub lanes: u32,
    pub length: f64,
    pub speed: f64,
    /// Width of its lanes, metres (SUMO's default 3.2 where the net does not say).
    pub width: f64,
    /// Its start and end junctions (highway-env's road is such a node pair).
    pub from: String,
    pub to: String,
    /// Each lane's permissions, by SUMO lane index (empty: every lane open to all).
    pub lane_access: Vec<permissions::Access>,
}

#[derive(Debug, Clone, Default, PartialEq)]
pub struct NetInfo {
    pub edges: HashMap<String, EdgeInfo>,
    pub connections: HashSet<(String, String)>,
    /// Junction-internal lane id -> the edge and lane index it leads into.
    pub internal_lanes: HashMap<String, (String, i32)>,
    /// Lane id -> its shape (SUMO's points, x y), for non-internal lanes.
    pub lane_shapes: HashMap<String, Vec<(f64, f64)>>,
    /// The lanes (edge, index) that continue onto another edge: a lane absent here ends (an
    /// acceleration lane, a lane drop).
    pub continuing_lanes: HashSet<(String, u32)>,
}

impl NetInfo {
    /// The edge and lane index a vehicle is on, a junction-internal lane taken as the lane it
    /// leads into (highway-env has no junctions: its vehicles are always on a road).
    pub fn resolve_lane<'a>(&'a self, road: &'a str, lane: i32) -> (&'a str, i32) {
        if road.starts_with(':') {
            if let Some((e, l)) = self.internal_lanes.get(&format!("{road}_{lane}")) {
                return (e.as_str(), *l);
            }
        }
        (road, lane)
    }

    /// Whether a vehicle of class `vclass` may use lane `lane` of `edge`: the lane exists and
    /// its permissions admit the class. Edges the net file does not list (junction-internal
    /// ones) are taken as open.
    pub fn usable(&self, edge: &str, lane: i32, vclass: &str) -> bool {
        let Some(e) = self.edges.get(edge) else {
            return lane >= 0;
        };
        lane >= 0
            && (lane as u32) < e.lanes
            && e.lane_access
                .get(lane as usize)
                .is_none_or(|a| a.permits(vclass))
    }

    /// Whether the lanes to the driver's left (SUMO index + 1) and right of `lane` on `edge`
    /// are lanes the class may use; `lanes` is the count the caller already resolved.
    pub fn neighbours_usable(
        &self,
        edge: &str,
        lane: i32,
        lanes: u32,
        vclass: &str,
    ) -> (bool, bool) {
        let open = |l: i32| (0..lanes as i32).contains(&l) && self.usable(edge, l, vclass);
        (open(lane + 1), open(lane - 1))
    }

    /// highway-env's `is_connected_road(ego, other, route=None, depth)`: `other` is the ego's
    /// road or leads into it, or into a road reached from it within `depth` roads downstream.
    pub fn connected(&self, ego: &str, other: &str, depth: u32) -> bool {
        if ego == other {
            return true;
        }
        let (Some(e), Some(o)) = (self.edges.get(ego), self.edges.get(other)) else {
            return false;
        };
        if o.to == e.from {
            return true;
        }
        depth > 0
            && self
                .edges
                .iter()
                .filter(|(_, next)| next.from == e.to)
                .any(|(id, _)| self.connected(id, other, depth - 1))
    }

    /// The direction of lane `lane_id` at `pos` metres along it, SUMO degrees (0 = north,
    /// clockwise); `None` for lanes the net does not list.
    pub fn lane_heading(&self, lane_id: &str, pos: f64) -> Option<f64> {
        let shape = self.lane_shapes.get(lane_id)?;
        let mut walked = 0.0;
        let mut heading = None;
        for w in shape.windows(2) {
            let (dx, dy) = (w[1].0 - w[0].0, w[1].1 - w[0].1);
            let len = dx.hypot(dy);
            if len <= 0.0 {
                continue;
            }
            heading = Some(dx.atan2(dy).to_degrees());
            walked += len;
            if walked >= pos {
                break;
            }
        }
        heading
    }
}

/// A ready scenario.
#[derive(Debug, Clone)]
pub struct Scenario {
    /// The `.sumocfg`'s stem, e.g. `merge`.
    pub name: String,
    pub sumocfg: PathBuf,
    pub net_file: PathBuf,
    /// SUMO's step length in seconds (1.0 when the config does not set one, SUMO's default).
    pub step_length: f64,
    /// The files the `.sumocfg`'s `<input>` names (the network among them).
    pub inputs: Vec<PathBuf>,
    /// Its route and additional files (a traffic variant replaces the ones it rewrites).
    pub routes: Vec<PathBuf>,
    pub additional: Vec<PathBuf>,
    /// The traffic SUMO runs: the net's own unless [`Scenario::with_traffic`] chose another.
    pub traffic: crate::traffic::Traffic,
    /// SUMO options of that traffic (`--scale`, the rewritten type files); after the
    /// launcher's own, so they win.
    pub sumo_args: Vec<String>,
    pub ego_file: PathBuf,
    pub ego: EgoFile,
    pub net: NetInfo,
    /// The ego's vehicle type the harness added, where the scenario defines none
    /// ([`crate::ego_type`]); loaded after the scenario's own additional files.
    pub ego_type: Option<PathBuf>,
    /// The SUMO vehicle class of the ego's type: which lanes are lanes for it.
    pub ego_class: String,
    /// The output files its `.sumocfg` names, its additional files that name detector outputs,
    /// and where they go: each simulation writes them into a directory of its own under
    /// `output_dir` (a run's `sumo-output/`; the system's temporary directory where none is
    /// set), never beside the scenario ([`outputs`]).
    pub outputs: Vec<(String, String)>,
    pub detector_files: Vec<PathBuf>,
    pub output_dir: Option<PathBuf>,
}

impl Scenario {
    /// SHA-256 over the files that make this scenario: the `.sumocfg`, every file its
    /// `<input>` names (network, routes, additionals) and the ego file, each with its name, so
    /// that another network under the same stem is told apart from this one.
    pub fn content_hash(&self) -> Result<String> {
        use sha2::{Digest, Sha256};
        let mut files = vec![self.sumocfg.clone()];
        files.extend(self.inputs.iter().cloned());
        files.push(self.ego_file.clone());
        let mut h = Sha256::new();
        for f in &files {
            let bytes = fs::read(f).map_err(|error| ScenarioError::Read {
                path: f.clone(),
                error,
            })?;
            let name = f.file_name().map(|n| n.to_string_lossy().into_owned());
            h.update(name.unwrap_or_default().as_bytes());
            h.update((bytes.len() as u64).to_le_bytes());
            h.update(&bytes);
        }
        Ok(crate::fsutil::hex(&h.finalize()))
    }

    /// This scenario with `traffic` instead of the net's own (rewritten type files written
    /// first; the error names the file and the setting it cannot carry).
    pub fn with_traffic(mut self, traffic: &crate::traffic::Traffic) -> Result<Scenario> {
        let abs = |v: &[PathBuf]| -> Vec<PathBuf> {
            v.iter()
                .map(|p| p.canonicalize().unwrap_or_else(|_| p.clone()))
                .collect()
        };
        let mut args =
            crate::traffic::sumo_args(traffic, &abs(&self.routes), &abs(&self.additional))
                .map_err(|e| ScenarioError::Traffic(Box::new(e)))?;
        self.add_ego_type(&mut args, &abs(&self.additional));
        self.sumo_args = args;
        self.traffic = traffic.clone();
        Ok(self)
    }

    /// `args` with the added ego type after the additional files (`additional`, or the list
    /// `args` already replaces them with).
    fn add_ego_type(&self, args: &mut Vec<String>, additional: &[PathBuf]) {
        let Some(ty) = &self.ego_type else {
            return;
        };
        let ty = ty.display().to_string();
        if let Some(i) = args.iter().position(|a| a == "--additional-files") {
            if let Some(list) = args.get_mut(i + 1) {
                list.push(',');
                list.push_str(&ty);
                return;
            }
        }
        let mut list: Vec<String> = additional.iter().map(|p| p.display().to_string()).collect();
        list.push(ty);
        args.extend(["--additional-files".to_owned(), list.join(",")]);
    }

    /// Lanes of `edge` that are acceleration lanes (they sit on the right).
    pub fn aux_lanes_on(&self, edge: &str) -> u32 {
        self.ego.merge.as_ref().map_or(0, |m| {
            m.acceleration_lanes
                .iter()
                .filter(|l| l.rsplit_once('_').is_some_and(|(e, _)| e == edge))
                .count() as u32
        })
    }

    /// Simulation steps per 1 s policy step.
    /// The speeds the speed score maps to 0 and 1: the paper's 20 and 30 m/s, or the lowest and
    /// highest of the ego file's `[speeds]`.
    pub fn speed_score_range(&self) -> [f64; 2] {
        match self.ego.target_speeds(&self.net) {
            Some(t) if t.len() > 1 => [t[0], t[t.len() - 1]],
            _ => PAPER_SPEED_RANGE,
        }
    }

    pub fn substeps_per_second(&self) -> u32 {
        (1.0 / self.step_length).round().max(1.0) as u32
    }
}

/// The directory holding the shipped scenarios.
pub fn nets_dir(root: &Path) -> PathBuf {
    root.join("sumo_nets")
}

/// Resolves `--net`: a path to a `.sumocfg`, or a name (with or without `.sumocfg`) in
/// `sumo_nets/`.
pub fn resolve_sumocfg(net: &str, root: &Path) -> Result<PathBuf> {
    let as_path = PathBuf::from(net);
    if as_path.is_file() {
        return Ok(as_path);
    }
    let dir = nets_dir(root);
    let mut tried = vec![as_path.display().to_string()];
    for cand in [dir.join(net), dir.join(format!("{net}.sumocfg"))] {
        if cand.is_file() {
            return Ok(cand);
        }
        tried.push(cand.display().to_string());
    }
    Err(ScenarioError::UnknownNet {
        net: net.to_owned(),
        tried: tried.join(", "),
        dir: dir.display().to_string(),
        available: available_nets(root).join(", "),
    })
}

/// Names of the `.sumocfg` files in `sumo_nets/`.
pub fn available_nets(root: &Path) -> Vec<String> {
    let mut v: Vec<String> = fs::read_dir(nets_dir(root))
        .into_iter()
        .flatten()
        .filter_map(std::result::Result::ok)
        .filter_map(|e| {
            let n = e.file_name().to_string_lossy().into_owned();
            n.ends_with(".sumocfg").then_some(n)
        })
        .collect();
    v.sort();
    v
}

fn read(path: &Path) -> Result<String> {
    fs::read_to_string(path).map_err(|error| ScenarioError::Read {
        path: path.to_path_buf(),
        error,
    })
}

/// A scenario's name: its config's file name without `.sumocfg` (or SUMO's other suffix,
/// `.cfg`), which its ego file (`<name>.ego.toml`) carries too.
fn stem_of(sumocfg: &Path) -> String {
    let name = sumocfg
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    let stem = name
        .strip_suffix(".sumocfg")
        .or_else(|| name.strip_suffix(".cfg"))
        .unwrap_or(&name);
    stem.to_owned()
}

/// What a `.sumocfg` says about the network and the step length.
#[derive(Debug, Clone, PartialEq)]
pub struct SumoConfig {
    pub net_file: PathBuf,
    pub step_length: f64,
    /// Every file its `<input>` section names (network, routes, additionals; comma- or
    /// space-separated lists), relative to its directory.
    pub inputs: Vec<PathBuf>,
    /// Its `route-files` and `additional-files`, the lists a traffic variant replaces.
    pub routes: Vec<PathBuf>,
    pub additional: Vec<PathBuf>,
    /// The sublane model is on (`<lateral-resolution>` above 0).
    pub sublane: bool,
    /// The files it tells SUMO to write (`<output>`'s `*-output` and `*-dump`, `<report>`'s
    /// logs): option name and file name, redirected per simulation ([`Scenario::output_args`]).
    pub outputs: Vec<(String, String)>,
}

pub fn parse_sumocfg(path: &Path) -> Result<SumoConfig> {
    let text = read(path)?;
    let doc = roxmltree::Document::parse(&text).map_err(|e| ScenarioError::Xml {
        path: path.to_path_buf(),
        detail: e.to_string(),
    })?;
    let value_of = |tag: &str| {
        doc.descendants()
            .find(|n| n.has_tag_name(tag))
            .and_then(|n| n.attribute("value"))
            .map(str::to_owned)
    };
    let dir = path.parent().unwrap_or(Path::new("."));
    let net = value_of("net-file").ok_or_else(|| ScenarioError::Config {
        path: path.to_path_buf(),
        detail: "has no <net-file value=...>".into(),
    })?;
    let step_length = match value_of("step-length") {
        None => 1.0,
        Some(s) => s
            .trim()
            .parse::<f64>()
            .ok()
            .filter(|v| (0.001..=1.0).contains(v))
            .ok_or_else(|| ScenarioError::Config {
                path: path.to_path_buf(),
                detail: format!(
                    "<step-length value={s:?}> is not a number in [0.001, 1] seconds (SUMO's \
                     smallest step is 1 ms)"
                ),
            })?,
    };
    let files = |tag: Option<&str>| -> Vec<PathBuf> {
        doc.descendants()
            .filter(|n| n.has_tag_name("input"))
            .flat_map(|input| input.children().filter(roxmltree::Node::is_element))
            .filter(|c| tag.is_none_or(|t| c.has_tag_name(t)))
            .filter_map(|c| c.attribute("value"))
            .flat_map(|v| v.split([',', ' ']).map(str::trim).filter(|f| !f.is_empty()))
            .map(|f| dir.join(f))
            .collect()
    };
    let outputs = doc
        .descendants()
        .filter(|n| n.has_tag_name("output") || n.has_tag_name("report"))
        .flat_map(|sec| {
            let name = sec.tag_name().name();
            sec.children().filter(move |c| {
                c.is_element() && outputs::is_output_option(name, c.tag_name().name())
            })
        })
        .filter_map(|c| {
            Some((
                c.tag_name().name().to_owned(),
                c.attribute("value")?.to_owned(),
            ))
        })
        .filter(|(_, v)| !v.trim().is_empty())
        .collect();
    let sublane = value_of("lateral-resolution")
        .and_then(|v| v.trim().parse::<f64>().ok())
        .is_some_and(|r| r > 0.0);
    Ok(SumoConfig {
        net_file: dir.join(net.trim()),
        step_length,
        inputs: files(None),
        routes: files(Some("route-files")),
        additional: files(Some("additional-files")),
        sublane,
        outputs,
    })
}

/// Reads edges (with lane counts, lengths, speeds) and edge-to-edge connections of a net.
pub fn parse_net(path: &Path) -> Result<NetInfo> {
    let text = read(path)?;
    let doc = roxmltree::Document::parse(&text).map_err(|e| ScenarioError::Xml {
        path: path.to_path_buf(),
        detail: e.to_string(),
    })?;
    let mut net = NetInfo::default();
    let children = || doc.root_element().children();
    for e in children().filter(|n| n.has_tag_name("edge")) {
        add_edge(&mut net, e);
    }
    for c in children().filter(|n| n.has_tag_name("connection")) {
        add_connection(&mut net, c);
    }
    Ok(net)
}

/// A net's `<edge>`: its lanes' shapes and what the harness needs of it. Junction-internal
/// edges are left out, as are edges without an id.
fn add_edge(net: &mut NetInfo, e: roxmltree::Node) {
    if e.attribute("function") == Some("internal") {
        return;
    }
    let Some(id) = e.attribute("id") else {
        return;
    };
    let lanes: Vec<_> = e.children().filter(|n| n.has_tag_name("lane")).collect();
    for l in &lanes {
        if let (Some(lid), Some(shape)) = (l.attribute("id"), l.attribute("shape")) {
            net.lane_shapes.insert(lid.to_owned(), parse_shape(shape));
        }
    }
    let num = |n: &roxmltree::Node, a: &str| {
        n.attribute(a)
            .and_then(|v| v.parse::<f64>().ok())
            .unwrap_or(0.0)
    };
    let (length, speed) = lanes
        .first()
        .map_or((0.0, 0.0), |l| (num(l, "length"), num(l, "speed")));
    let width = lanes
        .first()
        .and_then(|l| l.attribute("width"))
        .and_then(|v| v.parse::<f64>().ok())
        .unwrap_or(3.2);
    net.edges.insert(
        id.to_owned(),
        EdgeInfo {
            lanes: lanes.len() as u32,
            length,
            speed,
            width,
            from: e.attribute("from").unwrap_or_default().to_owned(),
            to: e.attribute("to").unwrap_or_default().to_owned(),
            lane_access: lane_access(&lanes),
        },
    );
}

/// The permissions of an edge's lanes in SUMO index order (the net lists them so, but the
/// `index` attribute says).
fn lane_access(lanes: &[roxmltree::Node]) -> Vec<permissions::Access> {
    let mut out = vec![permissions::Access::All; lanes.len()];
    for (i, l) in lanes.iter().enumerate() {
        let index = l
            .attribute("index")
            .and_then(|v| v.parse::<usize>().ok())
            .unwrap_or(i);
        if let Some(slot) = out.get_mut(index) {
            *slot =
                permissions::Access::from_attributes(l.attribute("allow"), l.attribute("disallow"));
        }
    }
    out
}

/// A net's `<connection>`: between two normal edges an edge-to-edge link; from a junction's
/// internal lane, the lane it leads into.
fn add_connection(net: &mut NetInfo, c: roxmltree::Node) {
    let (Some(f), Some(t)) = (c.attribute("from"), c.attribute("to")) else {
        return;
    };
    if !f.starts_with(':') && !t.starts_with(':') {
        net.connections.insert((f.to_owned(), t.to_owned()));
        if let Some(l) = c.attribute("fromLane").and_then(|v| v.parse::<u32>().ok()) {
            net.continuing_lanes.insert((f.to_owned(), l));
        }
    } else if f.starts_with(':') && !t.starts_with(':') {
        let lane = |a: &str| c.attribute(a).and_then(|v| v.parse::<i32>().ok());
        if let (Some(fl), Some(tl)) = (lane("fromLane"), lane("toLane")) {
            net.internal_lanes
                .insert(format!("{f}_{fl}"), (t.to_owned(), tl));
        }
    }
}

/// SUMO's `shape` attribute: "x,y x,y ..."; unreadable points are skipped.
fn parse_shape(shape: &str) -> Vec<(f64, f64)> {
    shape
        .split_whitespace()
        .filter_map(|p| {
            let (x, y) = p.split_once(',')?;
            Some((x.parse().ok()?, y.parse().ok()?))
        })
        .collect()
}

/// Where a `.sumocfg`'s (or `.cfg`'s) own ego file is: `<stem>.ego.toml` beside it.
pub fn ego_file_beside(sumocfg: &Path) -> PathBuf {
    sumocfg
        .parent()
        .unwrap_or(Path::new("."))
        .join(format!("{}.ego.toml", stem_of(sumocfg)))
}

/// Finds `<stem>.ego.toml` beside the `.sumocfg`, else in `configs/`.
pub fn ego_file_for(sumocfg: &Path, root: &Path) -> Result<PathBuf> {
    let stem = stem_of(sumocfg);
    let beside = ego_file_beside(sumocfg);
    if beside.is_file() {
        return Ok(beside);
    }
    let in_configs = root.join("configs").join(format!("{stem}.ego.toml"));
    if in_configs.is_file() {
        return Ok(in_configs);
    }
    Err(ScenarioError::MissingEgo {
        sumocfg: sumocfg.to_path_buf(),
        beside,
        in_configs,
    })
}

pub fn parse_ego_file(path: &Path) -> Result<EgoFile> {
    let text = read(path)?;
    toml::from_str(&text).map_err(|error| ScenarioError::Toml {
        path: path.to_path_buf(),
        error,
    })
}

fn check_start(path: &Path, field: &str, s: &EgoStart, net: &NetInfo) -> Result<()> {
    let bad = |f: &str, detail: String| invalid(path, &format!("{field}.{f}"), detail);
    let Some(first) = s.route.first() else {
        return Err(bad(
            "route",
            "is empty; list the edges the ego drives".into(),
        ));
    };
    for (i, e) in s.route.iter().enumerate() {
        if !net.edges.contains_key(e) {
            let mut known: Vec<&String> = net.edges.keys().collect();
            known.sort();
            return Err(bad(
                "route",
                format!("edge {e:?} (entry {i}) is not in the network; its edges: {known:?}"),
            ));
        }
    }
    for w in s.route.windows(2) {
        if !net.connections.contains(&(w[0].clone(), w[1].clone())) {
            return Err(bad(
                "route",
                format!("edge {:?} is not connected to {:?}", w[0], w[1]),
            ));
        }
    }
    let edge = &net.edges[first];
    if s.depart_lane >= edge.lanes {
        return Err(bad(
            "depart_lane",
            format!(
                "{} but edge {first:?} has {} lane(s) (0 = rightmost)",
                s.depart_lane, edge.lanes
            ),
        ));
    }
    if !(0.0..=edge.length).contains(&s.depart_pos) {
        return Err(bad(
            "depart_pos",
            format!(
                "{} is outside edge {first:?} (0 ..= {} m)",
                s.depart_pos, edge.length
            ),
        ));
    }
    if !(0.0..=70.0).contains(&s.depart_speed) {
        return Err(bad(
            "depart_speed",
            format!("{} m/s; expected 0 ..= 70", s.depart_speed),
        ));
    }
    // SUMO refuses a departure faster than the lane lets the ego drive, naming only the
    // vehicle; a net that states no limit reads 0 here and is left to SUMO.
    if edge.speed > 0.0 && s.depart_speed > edge.speed + 1e-6 {
        return Err(bad(
            "depart_speed",
            format!(
                "{} m/s is above the speed limit of edge {first:?} ({:.2} m/s); expected at most that",
                s.depart_speed, edge.speed
            ),
        ));
    }
    Ok(())
}

/// The longest episode or warm-up, simulated seconds.
pub const MAX_EPISODE_S: f64 = 86_400.0;

/// Checks an ego file against the network it will drive on.
pub fn validate_ego(path: &Path, ego: &EgoFile, net: &NetInfo) -> Result<()> {
    check_start(path, "ego", &ego.ego.main_start(), net)?;
    if let Some(r) = &ego.ego.ramp {
        check_start(path, "ego.ramp", r, net)?;
    }
    check_durations(path, &ego.episode)?;
    if let Some(sp) = &ego.speeds {
        check_speeds(path, sp, net, &ego.ego.route)?;
    }
    if let Some(m) = &ego.merge {
        check_merge(path, m, net)?;
    }
    if let Some(g) = &ego.episode.goal {
        check_goal(path, g, &ego.ego.route, net)?;
    }
    Ok(())
}

fn invalid(path: &Path, field: &str, detail: String) -> ScenarioError {
    ScenarioError::Invalid {
        path: path.to_path_buf(),
        field: field.to_owned(),
        detail,
    }
}

fn check_durations(path: &Path, episode: &EpisodeSection) -> Result<()> {
    // An episode's steps are kept in memory, one per second: a day is the most either
    // duration can sensibly be.
    let (d, w) = (episode.duration_s, episode.warmup_s);
    if !(d > 0.0 && d <= MAX_EPISODE_S) {
        return Err(invalid(
            path,
            "episode.duration_s",
            format!("{d}; expected seconds in (0, {MAX_EPISODE_S}]"),
        ));
    }
    if !(0.0..=MAX_EPISODE_S).contains(&w) {
        return Err(invalid(
            path,
            "episode.warmup_s",
            format!("{w}; expected seconds in [0, {MAX_EPISODE_S}]"),
        ));
    }
    Ok(())
}

/// Exactly one of `target` and `of_limit`, increasing and positive; a fraction needs a route
/// whose net states a limit.
fn check_speeds(path: &Path, sp: &SpeedsSection, net: &NetInfo, route: &[String]) -> Result<()> {
    let (field, values, max) = match (&sp.target, &sp.of_limit) {
        (Some(t), None) => ("speeds.target", t, 70.0),
        (None, Some(f)) => ("speeds.of_limit", f, 2.0),
        _ => {
            return Err(invalid(
                path,
                "speeds",
                "expected exactly one of `target` (m/s) and `of_limit` (fractions)".into(),
            ))
        }
    };
    let ok = !values.is_empty()
        && values
            .iter()
            .all(|v| v.is_finite() && *v > 0.0 && *v <= max)
        && values.windows(2).all(|w| w[0] < w[1]);
    if !ok {
        return Err(invalid(
            path,
            field,
            format!("{values:?}; expected increasing values in (0, {max}]"),
        ));
    }
    if sp.of_limit.is_some() && route_limit(net, route) <= 0.0 {
        return Err(invalid(
            path,
            field,
            "the ego's route states no speed limit; use `target` (m/s)".into(),
        ));
    }
    Ok(())
}

fn check_merge(path: &Path, m: &MergeSection, net: &NetInfo) -> Result<()> {
    for (i, lane) in m.acceleration_lanes.iter().enumerate() {
        let ok = lane.rsplit_once('_').is_some_and(|(edge, idx)| {
            net.edges
                .get(edge)
                .zip(idx.parse::<u32>().ok())
                .is_some_and(|(e, k)| k < e.lanes)
        });
        if !ok {
            return Err(invalid(
                path,
                "merge.acceleration_lanes",
                format!("lane {lane:?} (entry {i}) is not in the network (expected EDGE_INDEX)"),
            ));
        }
    }
    for e in &m.ramp_edges {
        if !net.edges.contains_key(e) {
            return Err(invalid(
                path,
                "merge.ramp_edges",
                format!("edge {e:?} is not in the network"),
            ));
        }
    }
    Ok(())
}

/// The goal must lie on the ego's (main) route, inside its edge.
fn check_goal(path: &Path, g: &Goal, route: &[String], net: &NetInfo) -> Result<()> {
    let Some(edge) = net.edges.get(&g.edge) else {
        return Err(invalid(
            path,
            "episode.goal.edge",
            format!("edge {:?} is not in the network", g.edge),
        ));
    };
    if !route.contains(&g.edge) {
        return Err(invalid(
            path,
            "episode.goal.edge",
            format!("edge {:?} is not on the ego's route {route:?}", g.edge),
        ));
    }
    if !(0.0..=edge.length).contains(&g.pos) {
        return Err(invalid(
            path,
            "episode.goal.pos",
            format!(
                "{} is outside edge {:?} (0 ..= {} m)",
                g.pos, g.edge, edge.length
            ),
        ));
    }
    Ok(())
}

impl Scenario {
    /// Loads and validates the scenario `--net` names.
    pub fn load(net: &str, root: &Path) -> Result<Scenario> {
        let sumocfg = resolve_sumocfg(net, root)?;
        let sumocfg = sumocfg.canonicalize().unwrap_or(sumocfg);
        let cfg = parse_sumocfg(&sumocfg)?;
        let net_info = parse_net(&cfg.net_file)?;
        let ego_file = ego_file_for(&sumocfg, root)?;
        let ego = parse_ego_file(&ego_file)?;
        validate_ego(&ego_file, &ego, &net_info)?;
        let files: Vec<PathBuf> = cfg.routes.iter().chain(&cfg.additional).cloned().collect();
        let (ego_type, ego_class) = match ego_type::class_in(&files)? {
            Some(class) => (None, class),
            None => (
                Some(ego_type::write_in(&ego_type::generated_dir(), cfg.sublane)?),
                ego_type::OUR_VCLASS.to_owned(),
            ),
        };
        let detector_files = outputs::detector_files(&cfg.additional)?;
        let mut scenario = Scenario {
            name: stem_of(&sumocfg),
            sumocfg,
            net_file: cfg.net_file,
            step_length: cfg.step_length,
            inputs: cfg.inputs,
            routes: cfg.routes,
            additional: cfg.additional,
            traffic: crate::traffic::Traffic::default(),
            sumo_args: Vec::new(),
            ego_file,
            ego,
            net: net_info,
            ego_type,
            ego_class,
            outputs: cfg.outputs,
            detector_files,
            output_dir: None,
        };
        let mut args = Vec::new();
        let additional: Vec<PathBuf> = scenario
            .additional
            .iter()
            .map(|p| p.canonicalize().unwrap_or_else(|_| p.clone()))
            .collect();
        scenario.add_ego_type(&mut args, &additional);
        scenario.sumo_args = args;
        Ok(scenario)
    }
}

/// The `.netccfg` files (netconvert configurations) in `dir`, sorted.
pub fn netconvert_configs(dir: &Path) -> Vec<PathBuf> {
    let mut v: Vec<PathBuf> = fs::read_dir(dir)
        .into_iter()
        .flatten()
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.extension().is_some_and(|x| x == "netccfg"))
        .collect();
    v.sort();
    v
}

/// Runs `netconvert -c CONFIG`, writing to `output` when given (else where the config says).
pub fn run_netconvert(netconvert: &Path, config: &Path, output: Option<&Path>) -> Result<()> {
    let mut cmd = Command::new(netconvert);
    cmd.arg("-c").arg(config);
    if let Some(o) = output {
        cmd.arg("--output-file").arg(o);
    }
    let out = cmd.output().map_err(|e| ScenarioError::Netconvert {
        config: config.to_path_buf(),
        detail: format!("cannot run {}: {e}", netconvert.display()),
    })?;
    if !out.status.success() {
        return Err(ScenarioError::Netconvert {
            config: config.to_path_buf(),
            detail: format!("{}: {}", out.status, String::from_utf8_lossy(&out.stderr)),
        });
    }
    Ok(())
}

/// `nets build`: every `*.netccfg` in `sumo_nets/` through `netconvert` (of SUMO `version`)
/// into a temporary file, compared with its committed `.net.xml` and written over it where
/// they differ, or with `check`, only listed (an error naming the stale files); one line per
/// net on stdout.
pub fn rebuild_nets(netconvert: &Path, version: &str, root: &Path, check: bool) -> Result<()> {
    let dir = nets_dir(root);
    let configs = netconvert_configs(&dir);
    if configs.is_empty() {
        return Err(ScenarioError::NoNetconvertConfigs { dir });
    }
    let io = |what: String| move |error| ScenarioError::Io { what, error };
    let tmp = tempfile::tempdir().map_err(io("creating a temporary directory".into()))?;
    let mut stale = Vec::new();
    for cfg in &configs {
        let name = cfg
            .file_stem()
            .map(|s| s.to_string_lossy().into_owned())
            .unwrap_or_default();
        let committed = dir.join(format!("{name}.net.xml"));
        let fresh = tmp.path().join(format!("{name}.net.xml"));
        run_netconvert(netconvert, cfg, Some(&fresh))?;
        let new = fs::read_to_string(&fresh).map_err(io(format!("reading {}", fresh.display())))?;
        let old = fs::read_to_string(&committed).unwrap_or_default();
        if strip_generated_header(&new) == strip_generated_header(&old) {
            println!("{}: up to date", committed.display());
        } else if check {
            stale.push(committed.display().to_string());
        } else {
            crate::fsutil::write_atomic(&committed, new.as_bytes())
                .map_err(io(format!("writing {}", committed.display())))?;
            println!("{}: rebuilt with netconvert {version}", committed.display());
        }
    }
    if !stale.is_empty() {
        return Err(ScenarioError::Stale { stale });
    }
    Ok(())
}

/// A net file without netconvert's leading `<!-- generated on ... -->` comment, which holds
/// the date, the version and the command line and so differs between otherwise equal builds.
pub fn strip_generated_header(xml: &str) -> &str {
    let s = xml.trim_start();
    let s = s
        .strip_prefix("<?xml")
        .and_then(|r| r.find("?>").map(|i| &r[i + 2..]))
        .unwrap_or(s)
        .trim_start();
    match s
        .strip_prefix("<!--")
        .and_then(|r| r.find("-->").map(|i| &r[i + 3..]))
    {
        Some(rest) => rest.trim_start(),
        None => s,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn strips_the_generated_comment_only() {
        let a =
            "<?xml version=\"1.0\"?>\n<!-- generated on 2026 by netconvert -->\n<net a=\"1\"/>\n";
        let b = "<?xml version=\"1.0\"?>\n<!-- generated on 2027 by netconvert v2 -->\n<net a=\"1\"/>\n";
        assert_eq!(strip_generated_header(a), strip_generated_header(b));
        assert_eq!(strip_generated_header(a), "<net a=\"1\"/>\n");
        let c = "<?xml version=\"1.0\"?>\n<!-- x -->\n<net a=\"2\"/>\n";
        assert_ne!(strip_generated_header(a), strip_generated_header(c));
    }

    fn net() -> NetInfo {
        let mut n = NetInfo::default();
        for (id, lanes) in [("a", 2), ("b", 3)] {
            n.edges.insert(
                id.into(),
                EdgeInfo {
                    lanes,
                    length: 100.0,
                    speed: 30.0,
                    width: 3.2,
                    from: format!("{id}0"),
                    to: format!("{id}1"),
                    lane_access: Vec::new(),
                },
            );
        }
        n.connections.insert(("a".into(), "b".into()));
        n
    }

    fn ego(route: &[&str], lane: u32, pos: f64) -> EgoFile {
        EgoFile {
            ego: EgoSection {
                route: route.iter().map(std::string::ToString::to_string).collect(),
                depart_lane: lane,
                depart_pos: pos,
                depart_speed: 25.0,
                ramp: None,
            },
            episode: EpisodeSection {
                duration_s: 40.0,
                warmup_s: 10.0,
                goal: None,
            },
            merge: None,
            speeds: None,
        }
    }

    #[test]
    fn validation_names_the_field() {
        let p = Path::new("x.ego.toml");
        assert!(validate_ego(p, &ego(&["a", "b"], 1, 50.0), &net()).is_ok());
        let e = validate_ego(p, &ego(&["a", "zz"], 0, 5.0), &net())
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("x.ego.toml") && e.contains("ego.route") && e.contains("\"zz\""),
            "{e}"
        );
        let e = validate_ego(p, &ego(&["b", "a"], 0, 5.0), &net())
            .unwrap_err()
            .to_string();
        assert!(e.contains("not connected"), "{e}");
        let e = validate_ego(p, &ego(&["a"], 2, 5.0), &net())
            .unwrap_err()
            .to_string();
        assert!(e.contains("ego.depart_lane") && e.contains("2 lane"), "{e}");
        let e = validate_ego(p, &ego(&["a"], 0, 500.0), &net())
            .unwrap_err()
            .to_string();
        assert!(e.contains("ego.depart_pos"), "{e}");
        let mut fast = ego(&["a"], 0, 5.0);
        fast.ego.depart_speed = 31.0;
        let e = validate_ego(p, &fast, &net()).unwrap_err().to_string();
        assert!(
            e.contains("ego.depart_speed") && e.contains("speed limit") && e.contains("30.00"),
            "{e}"
        );
        let mut g = ego(&["a"], 0, 5.0);
        g.episode.goal = Some(Goal {
            edge: "b".into(),
            pos: 1.0,
        });
        let e = validate_ego(p, &g, &net()).unwrap_err().to_string();
        assert!(
            e.contains("episode.goal.edge") && e.contains("not on the ego's route"),
            "{e}"
        );
    }

    #[test]
    fn a_cfg_and_a_sumocfg_name_their_ego_file_alike() {
        assert_eq!(stem_of(Path::new("a/mine.sumocfg")), "mine");
        assert_eq!(stem_of(Path::new("a/mine.cfg")), "mine");
        assert_eq!(stem_of(Path::new("a/mine.net.cfg")), "mine.net");
    }

    #[test]
    fn lanes_closed_to_the_ego_are_no_lanes() {
        use permissions::Access;
        let mut n = net();
        let b = n.edges.get_mut("b").unwrap();
        b.lane_access = vec![
            Access::from_attributes(Some("emergency"), None),
            Access::All,
            Access::from_attributes(None, Some("all")),
        ];
        assert!(!n.usable("b", 0, "passenger") && n.usable("b", 0, "emergency"));
        assert!(n.usable("b", 1, "passenger") && !n.usable("b", 3, "passenger"));
        assert_eq!(n.neighbours_usable("b", 1, 3, "passenger"), (false, false));
        assert_eq!(n.neighbours_usable("a", 0, 2, "passenger"), (true, false));
    }

    #[test]
    fn unknown_toml_fields_are_rejected_by_name() {
        let text = "[ego]\nroute=[\"a\"]\ndepart_lane=0\ndepart_pos=1.0\ncolour=1\n[episode]\nduration_s=1.0\nwarmup_s=0.0\n";
        let e = toml::from_str::<EgoFile>(text).unwrap_err().to_string();
        assert!(e.contains("colour"), "{e}");
    }
}
