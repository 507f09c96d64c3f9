//! `scenario from-osm`: an OpenStreetMap extract to a scenario. SUMO's own `netconvert` builds
//! the network with its OSM type map and ramp guessing (motorways and trunk roads by default);
//! we write a demand of flows from every entry edge to the exits it reaches, with the shipped
//! nets' vehicle-type mix, a `.sumocfg` like theirs, and the ego file `scenario init` would
//! propose. The text of each file is built by pure functions; only [`convert`] runs anything.

use std::collections::BTreeSet;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::process::Command;

use super::demand::shortest_path;
use super::{NetInfo, Result, ScenarioError};

/// The OSM road types kept by default: motorways and trunk roads with their links.
pub const MOTORWAY_TYPES: &str = "highway.motorway,highway.motorway_link,highway.trunk,\
                                  highway.trunk_link";

/// Vehicles per hour per lane of an entry edge (the shipped highway's 1,333 per lane is dense;
/// this is moderate traffic), and the least an entry gets.
const PER_LANE_PER_HOUR: f64 = 600.0;

/// netconvert's arguments for `osm` into `net`: SUMO's OSM type map, ramps guessed, junction
/// clusters joined, isolated pieces dropped, only `types` kept (all roads where `None`).
pub fn netconvert_args(osm: &Path, net: &Path, typemap: &Path, types: Option<&str>) -> Vec<String> {
    let mut a: Vec<String> = [
        "--osm-files",
        &osm.display().to_string(),
        "--type-files",
        &typemap.display().to_string(),
        "--output-file",
        &net.display().to_string(),
        "--ramps.guess",
        "true",
        "--junctions.join",
        "true",
        "--remove-edges.isolated",
        "true",
        "--keep-edges.by-vclass",
        "passenger",
        "--geometry.remove",
        "true",
        "--no-turnarounds",
        "true",
        "--output.street-names",
        "true",
    ]
    .map(str::to_owned)
    .to_vec();
    if let Some(t) = types {
        a.extend(["--keep-edges.by-type".to_owned(), t.to_owned()]);
    }
    a
}

/// Runs netconvert; its error output names the problem when it fails.
pub fn convert(netconvert: &Path, args: &[String], osm: &Path) -> Result<()> {
    let out = Command::new(netconvert)
        .args(args)
        .output()
        .map_err(|error| ScenarioError::Io {
            what: format!("running {}", netconvert.display()),
            error,
        })?;
    if out.status.success() {
        return Ok(());
    }
    Err(ScenarioError::Netconvert {
        config: osm.to_path_buf(),
        detail: String::from_utf8_lossy(&out.stderr).trim().to_owned(),
    })
}

/// Edges no other edge leads into (where traffic enters) and edges that lead nowhere (where it
/// leaves), sorted.
fn entries_and_exits(net: &NetInfo) -> (Vec<String>, BTreeSet<String>) {
    let into: BTreeSet<&String> = net.connections.iter().map(|(_, t)| t).collect();
    let out_of: BTreeSet<&String> = net.connections.iter().map(|(f, _)| f).collect();
    let mut entries: Vec<String> = net
        .edges
        .keys()
        .filter(|e| !into.contains(e))
        .cloned()
        .collect();
    entries.sort();
    let exits = net
        .edges
        .keys()
        .filter(|e| !out_of.contains(e))
        .cloned()
        .collect();
    (entries, exits)
}

/// The route file: one flow per entry edge and exit it reaches, the entry's
/// `PER_LANE_PER_HOUR` per lane shared among its exits, over `end_s` seconds; vehicles of type
/// `traffic` (the shipped nets' car and truck mix, in `vtypes.add.xml`).
pub fn routes_xml(net: &NetInfo, end_s: f64) -> std::result::Result<String, String> {
    let (entries, exits) = entries_and_exits(net);
    let mut out = String::from(
        "<?xml version=\"1.0\" encoding=\"UTF-8\"?>\n\
         <!-- Written by `sumo-llm-rl scenario from-osm`: flows from every entry edge to every \
         exit it reaches. -->\n<routes>\n",
    );
    let mut flows = 0;
    for entry in &entries {
        let paths: Vec<Vec<String>> = exits
            .iter()
            .filter_map(|x| shortest_path(net, entry, x))
            .filter(|p| p.len() > 1 || exits.contains(entry))
            .collect();
        let lanes = net.edges[entry].lanes.max(1);
        let per_path = PER_LANE_PER_HOUR * f64::from(lanes) / paths.len().max(1) as f64;
        for (k, p) in paths.iter().enumerate() {
            let id = format!("{entry}_{k}");
            let _ = writeln!(
                out,
                "    <route id=\"r_{id}\" edges=\"{}\"/>\n    <flow id=\"f_{id}\" type=\"traffic\" \
                 route=\"r_{id}\" begin=\"0\" end=\"{end_s}\" vehsPerHour=\"{per_path:.0}\" \
                 departLane=\"best\" departPos=\"base\" departSpeed=\"max\"/>",
                p.join(" ")
            );
            flows += 1;
        }
    }
    if flows == 0 {
        return Err("the network has no route from an entry edge to an exit".into());
    }
    out.push_str("</routes>\n");
    Ok(out)
}

/// The shipped nets' vehicle types (85 % cars, 15 % trucks, as `traffic`; and the ego's).
pub const VTYPES_XML: &str = include_str!("../../sumo_nets/vtypes.add.xml");

/// The `.sumocfg`: the shipped nets' settings (0.1 s steps, 1 s lane changes, junction
/// collisions checked) over the written network, routes and vehicle types.
pub fn sumocfg_xml(name: &str) -> String {
    format!(
        "<?xml version=\"1.0\" encoding=\"UTF-8\"?>\n\
         <!-- Written by `sumo-llm-rl scenario from-osm`. -->\n<configuration>\n    <input>\n        \
         <net-file value=\"{name}.net.xml\"/>\n        <route-files value=\"{name}.rou.xml\"/>\n        \
         <additional-files value=\"vtypes.add.xml\"/>\n    </input>\n    <time>\n        \
         <step-length value=\"0.1\"/>\n    </time>\n    <processing>\n        \
         <lanechange.duration value=\"1.0\"/>\n        <collision.check-junctions value=\"true\"/>\n        \
         <time-to-teleport value=\"300\"/>\n    </processing>\n    <report>\n        \
         <no-step-log value=\"true\"/>\n        <duration-log.disable value=\"true\"/>\n    \
         </report>\n</configuration>\n"
    )
}

/// Where `scenario from-osm FILE` writes: `--out DIR`, else a folder beside the file named
/// after it; the scenario's name is the file's stem (`.osm`, `.osm.xml`, `.pbf` removed).
pub fn names(osm: &Path, out: Option<&Path>) -> (PathBuf, String) {
    let file = osm.file_name().and_then(|n| n.to_str()).unwrap_or("osm");
    let mut stem = file;
    for ext in [".xml", ".pbf", ".osm", ".gz"] {
        stem = stem.strip_suffix(ext).unwrap_or(stem);
    }
    let stem = if stem.is_empty() { "osm" } else { stem }.to_owned();
    let dir = out.map_or_else(|| osm.with_file_name(&stem), Path::to_path_buf);
    (dir, stem)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scenario::EdgeInfo;

    #[test]
    fn flows_run_from_each_entry_to_the_exits_it_reaches() {
        let mut net = NetInfo::default();
        for (id, lanes) in [("main", 2), ("ramp", 1), ("out", 3)] {
            net.edges.insert(
                id.into(),
                EdgeInfo {
                    lanes,
                    length: 100.0,
                    speed: 22.0,
                    width: 3.2,
                    from: String::new(),
                    to: String::new(),
                    lane_access: Vec::new(),
                },
            );
        }
        for (a, b) in [("main", "out"), ("ramp", "out")] {
            net.connections.insert((a.into(), b.into()));
        }
        let xml = routes_xml(&net, 7200.0).unwrap();
        assert!(
            xml.contains("edges=\"main out\"") && xml.contains("edges=\"ramp out\""),
            "{xml}"
        );
        assert!(
            xml.contains("vehsPerHour=\"1200\"") && xml.contains("vehsPerHour=\"600\""),
            "{xml}"
        );
        assert_eq!(
            names(Path::new("/x/a391.osm.xml"), None),
            (PathBuf::from("/x/a391"), "a391".to_owned())
        );
    }
}
