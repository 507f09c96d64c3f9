//! The ego's vehicle type, where a scenario has none: every agent drives a vehicle of type
//! `ego`, which our nets define in `vtypes.add.xml` and a scenario brought from elsewhere does
//! not. The harness then adds one of its own, as an additional file written once per content
//! (like the traffic variants), with the lane-change model the scenario's settings require:
//! SL2015 where the `.sumocfg` turns on the sublane model (`lateral-resolution`), LC2013
//! otherwise, which SUMO refuses under sublanes. A scenario's own `ego` type always wins.

use std::path::{Path, PathBuf};

use super::permissions::DEFAULT_VCLASS;
use super::{Result, ScenarioError};

/// The vehicle type every agent's vehicle is inserted with.
pub const EGO_TYPE: &str = "ego";

/// The class of the type the harness adds.
pub const OUR_VCLASS: &str = DEFAULT_VCLASS;

/// The vehicle class of the `vType` with id `ego` that one of `files` (route and additional
/// files) defines (SUMO's default where it names none), or `None` where none does.
pub fn class_in(files: &[PathBuf]) -> Result<Option<String>> {
    for path in files {
        let text = std::fs::read_to_string(path).map_err(|error| ScenarioError::Read {
            path: path.clone(),
            error,
        })?;
        // Large route files rarely name it; only those that do are parsed.
        if !text.contains(EGO_TYPE) {
            continue;
        }
        let doc = roxmltree::Document::parse(&text).map_err(|e| ScenarioError::Xml {
            path: path.clone(),
            detail: e.to_string(),
        })?;
        if let Some(t) = doc
            .descendants()
            .find(|n| n.has_tag_name("vType") && n.attribute("id") == Some(EGO_TYPE))
        {
            let class = t.attribute("vClass").unwrap_or(DEFAULT_VCLASS);
            return Ok(Some(class.to_owned()));
        }
    }
    Ok(None)
}

/// The type our nets give the ego (`sumo_nets/vtypes.add.xml`): a deterministic passenger
/// car (no driver imperfection, speed factor 1) with SUMO's models, `lc_model` for lanes.
pub fn additional_xml(lc_model: &str) -> String {
    format!(
        "<?xml version=\"1.0\" encoding=\"UTF-8\"?>\n\
         <!-- The ego's vehicle type, added by sumo-llm-rl because the scenario defines none. -->\n\
         <additional>\n    \
         <vType id=\"{EGO_TYPE}\" vClass=\"{OUR_VCLASS}\" length=\"5.0\" width=\"1.8\" minGap=\"2.5\" \
         maxSpeed=\"40.0\" accel=\"5.0\" decel=\"6.0\" emergencyDecel=\"9.0\" sigma=\"0\" tau=\"1.0\" \
         speedFactor=\"1.0\" speedDev=\"0\" carFollowModel=\"Krauss\" laneChangeModel=\"{lc_model}\" \
         color=\"1,0,0\"/>\n\
         </additional>\n"
    )
}

/// The lane-change model a scenario needs: SL2015 under the sublane model.
pub fn lc_model(sublane: bool) -> &'static str {
    if sublane {
        "SL2015"
    } else {
        "LC2013"
    }
}

/// Writes the ego's type for a scenario with (`sublane`) or without the sublane model into
/// `dir`, once per content; returns its path.
pub fn write_in(dir: &Path, sublane: bool) -> Result<PathBuf> {
    let xml = additional_xml(lc_model(sublane));
    let hash = crate::fsutil::sha256_hex(xml.as_bytes());
    let path = dir.join(format!("{}-ego.add.xml", &hash[..16]));
    if !path.is_file() {
        let werr = |error| ScenarioError::Io {
            what: format!("cannot write the ego's vehicle type to {}", path.display()),
            error,
        };
        std::fs::create_dir_all(dir).map_err(werr)?;
        crate::fsutil::write_atomic(&path, xml.as_bytes()).map_err(werr)?;
    }
    Ok(path)
}

/// Where generated scenario files go: beside the traffic variants.
pub fn generated_dir() -> PathBuf {
    std::env::temp_dir().join("sumo-llm-rl-traffic")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_scenarios_own_ego_type_is_found_and_others_are_not() {
        let d = tempfile::tempdir().unwrap();
        let own = d.path().join("own.add.xml");
        std::fs::write(&own, additional_xml("LC2013")).unwrap();
        let other = d.path().join("other.rou.xml");
        std::fs::write(
            &other,
            "<routes><vType id=\"egocar\"/><vehicle id=\"ego\" depart=\"0\"/></routes>",
        )
        .unwrap();
        assert_eq!(
            class_in(&[other.clone(), own]).unwrap().as_deref(),
            Some("passenger")
        );
        assert_eq!(class_in(std::slice::from_ref(&other)).unwrap(), None);
        assert_eq!(class_in(&[]).unwrap(), None);
        let bus = d.path().join("bus.add.xml");
        std::fs::write(
            &bus,
            "<additional><vType id=\"ego\" vClass=\"bus\"/></additional>",
        )
        .unwrap();
        assert_eq!(class_in(&[other, bus]).unwrap().as_deref(), Some("bus"));
    }

    #[test]
    fn the_generated_type_follows_the_lane_model_and_is_written_once() {
        let d = tempfile::tempdir().unwrap();
        let a = write_in(d.path(), false).unwrap();
        let b = write_in(d.path(), true).unwrap();
        assert_ne!(a, b);
        assert_eq!(write_in(d.path(), false).unwrap(), a);
        let text = std::fs::read_to_string(&b).unwrap();
        assert!(text.contains("laneChangeModel=\"SL2015\""), "{text}");
        assert_eq!(class_in(&[a]).unwrap().as_deref(), Some(OUR_VCLASS));
    }
}
