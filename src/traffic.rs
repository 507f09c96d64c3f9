//! Traffic variants of a scenario: demand scale (SUMO's `--scale`), truck share, driver
//! imperfection (Krauss `sigma`) and desired-speed spread. A variant other than the net's own
//! is a rewritten copy of the scenario's vehicle-type file (content-addressed, in the system's
//! temporary directory) plus SUMO options; the network and the routes stay as they are.
//!
//! Only background traffic changes: the vehicle types inside a `<vTypeDistribution>`. The ego's
//! type stands alone and is never touched.

use std::ops::Range;
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

/// `[traffic]` of the environment settings; every field's default is the net's own traffic.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Traffic {
    /// Multiplies every flow's demand (SUMO's `--scale`): 0.5 inserts half the vehicles.
    pub demand_scale: f64,
    /// Share of trucks among background vehicles, 0 ..= 1; unset: the net's own (15 % in the
    /// shipped nets).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub truck_share: Option<f64>,
    /// Krauss `sigma` (driver imperfection, 0 = perfect) of every background type; unset: each
    /// type's own (cars 0.5, trucks 0.4 in the shipped nets).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub sigma: Option<f64>,
    /// Multiplies the deviation of every background type's desired-speed factor: 0 gives every
    /// car the same desired speed, 2 twice the spread (still cut at the types' bounds).
    pub speed_spread: f64,
}

impl Default for Traffic {
    fn default() -> Self {
        Traffic {
            demand_scale: 1.0,
            truck_share: None,
            sigma: None,
            speed_spread: 1.0,
        }
    }
}

/// The accepted ranges, also named in errors and `--help`.
pub const DEMAND_SCALE_MAX: f64 = 4.0;
pub const SPEED_SPREAD_MAX: f64 = 4.0;

#[derive(Debug, thiserror::Error)]
pub enum TrafficError {
    #[error("cannot read {path}: {error}")]
    Read {
        path: PathBuf,
        error: std::io::Error,
    },
    #[error("{path}: not valid XML: {detail}")]
    Xml { path: PathBuf, detail: String },
    /// The scenario's vehicle types cannot carry the setting.
    #[error("{setting} cannot be applied to {path}: {detail}")]
    Unsupported {
        setting: &'static str,
        path: PathBuf,
        detail: String,
    },
    #[error("cannot write the traffic variant {path}: {error}")]
    Write {
        path: PathBuf,
        error: std::io::Error,
    },
}

impl Traffic {
    /// `(field, what is wrong)` for the first value out of range.
    pub fn validate(&self) -> Result<(), (&'static str, String)> {
        let in_range = |field, x: f64, lo: f64, lo_open: bool, hi: f64| {
            let ok = x.is_finite() && x <= hi && if lo_open { x > lo } else { x >= lo };
            let open = if lo_open { "(" } else { "[" };
            if ok {
                Ok(())
            } else {
                Err((
                    field,
                    format!("{x}; expected a number in {open}{lo}, {hi}]"),
                ))
            }
        };
        in_range(
            "traffic.demand_scale",
            self.demand_scale,
            0.0,
            true,
            DEMAND_SCALE_MAX,
        )?;
        if let Some(p) = self.truck_share {
            in_range("traffic.truck_share", p, 0.0, false, 1.0)?;
        }
        if let Some(s) = self.sigma {
            in_range("traffic.sigma", s, 0.0, false, 1.0)?;
        }
        in_range(
            "traffic.speed_spread",
            self.speed_spread,
            0.0,
            false,
            SPEED_SPREAD_MAX,
        )
    }

    /// Whether the vehicle types are rewritten (anything but the demand differs).
    fn rewrites_types(&self) -> bool {
        self.truck_share.is_some() || self.sigma.is_some() || self.speed_spread != 1.0
    }

    /// A short label, e.g. `1x` or `1.5x trucks 0.3 sigma 0.2`, for tables and progress.
    pub fn label(&self) -> String {
        let mut s = format!("{}x", self.demand_scale);
        if let Some(p) = self.truck_share {
            s.push_str(&format!(" trucks {p}"));
        }
        if let Some(x) = self.sigma {
            s.push_str(&format!(" sigma {x}"));
        }
        if self.speed_spread != 1.0 {
            s.push_str(&format!(" spread {}x", self.speed_spread));
        }
        s
    }
}

/// The SUMO options that give `traffic` on a scenario whose `.sumocfg` loads `routes` and
/// `additional` (absolute paths): `--scale`, and with rewritten types the file lists with the
/// rewritten copies in place of the originals. Writes the copies first.
pub fn sumo_args(
    traffic: &Traffic,
    routes: &[PathBuf],
    additional: &[PathBuf],
) -> Result<Vec<String>, TrafficError> {
    let mut args = Vec::new();
    if traffic.demand_scale != 1.0 {
        args.extend(["--scale".to_owned(), traffic.demand_scale.to_string()]);
    }
    if !traffic.rewrites_types() {
        return Ok(args);
    }
    let mut found = false;
    for (option, files) in [
        ("--route-files", routes),
        ("--additional-files", additional),
    ] {
        let mut list = Vec::new();
        let mut changed = false;
        for f in files {
            match rewrite_file(f, traffic)? {
                Some(copy) => {
                    list.push(copy);
                    changed = true;
                }
                None => list.push(f.clone()),
            }
        }
        if changed {
            found = true;
            let joined: Vec<String> = list.iter().map(|p| p.display().to_string()).collect();
            args.extend([option.to_owned(), joined.join(",")]);
        }
    }
    if !found {
        let path = additional.first().or(routes.first()).cloned();
        return Err(TrafficError::Unsupported {
            setting: first_setting(traffic),
            path: path.unwrap_or_default(),
            detail: "no <vTypeDistribution> with <vType> children in the scenario's route or \
                     additional files; background traffic must be drawn from one"
                .into(),
        });
    }
    Ok(args)
}

fn first_setting(t: &Traffic) -> &'static str {
    if t.truck_share.is_some() {
        "traffic.truck_share"
    } else if t.sigma.is_some() {
        "traffic.sigma"
    } else {
        "traffic.speed_spread"
    }
}

/// The rewritten copy of `path`, or `None` when it holds no vehicle-type distribution.
fn rewrite_file(path: &Path, traffic: &Traffic) -> Result<Option<PathBuf>, TrafficError> {
    let text = std::fs::read_to_string(path).map_err(|error| TrafficError::Read {
        path: path.to_path_buf(),
        error,
    })?;
    let Some(new) = rewrite(&text, path, traffic)? else {
        return Ok(None);
    };
    let stem = path
        .file_name()
        .map_or("traffic".into(), |n| n.to_string_lossy().into_owned());
    let hash = crate::fsutil::sha256_hex(new.as_bytes());
    let dir = std::env::temp_dir().join("sumo-llm-rl-traffic");
    let copy = dir.join(format!("{}-{stem}", &hash[..16]));
    if !copy.is_file() {
        let werr = |error| TrafficError::Write {
            path: copy.clone(),
            error,
        };
        std::fs::create_dir_all(&dir).map_err(werr)?;
        crate::fsutil::write_atomic(&copy, new.as_bytes()).map_err(werr)?;
    }
    Ok(Some(copy))
}

/// One attribute edit: replace `range` of the text (empty range: insert) with `text`.
struct Edit {
    range: Range<usize>,
    text: String,
}

/// `text` with every distribution's types rewritten; `None` when it has none.
fn rewrite(text: &str, path: &Path, traffic: &Traffic) -> Result<Option<String>, TrafficError> {
    let doc = roxmltree::Document::parse(text).map_err(|e| TrafficError::Xml {
        path: path.to_path_buf(),
        detail: e.to_string(),
    })?;
    let mut edits = Vec::new();
    let mut any = false;
    for dist in doc
        .descendants()
        .filter(|n| n.has_tag_name("vTypeDistribution"))
    {
        let types: Vec<_> = dist
            .children()
            .filter(|n| n.has_tag_name("vType"))
            .collect();
        if types.is_empty() {
            continue;
        }
        any = true;
        let unsupported = |setting, detail: String| TrafficError::Unsupported {
            setting,
            path: path.to_path_buf(),
            detail: format!(
                "vTypeDistribution {:?}: {detail}",
                dist.attribute("id").unwrap_or("?")
            ),
        };
        if let Some(share) = traffic.truck_share {
            truck_edits(&types, share, &mut edits)
                .map_err(|d| unsupported("traffic.truck_share", d))?;
        }
        for t in &types {
            if let Some(s) = traffic.sigma {
                edits.push(set_attr(t, "sigma", &s.to_string()));
            }
            if traffic.speed_spread != 1.0 {
                edits.push(
                    spread_edit(t, traffic.speed_spread)
                        .map_err(|d| unsupported("traffic.speed_spread", d))?,
                );
            }
        }
    }
    if !any {
        return Ok(None);
    }
    edits.sort_by_key(|e| std::cmp::Reverse(e.range.start));
    let mut out = text.to_owned();
    for e in edits {
        out.replace_range(e.range, &e.text);
    }
    Ok(Some(out))
}

/// Sets (or adds) attribute `name` of `node` to `value`.
fn set_attr(node: &roxmltree::Node, name: &str, value: &str) -> Edit {
    if let Some(a) = node.attributes().find(|a| a.name() == name) {
        return Edit {
            range: a.range_value(),
            text: value.to_owned(),
        };
    }
    // Right after `<vType`.
    let at = node.range().start + 1 + node.tag_name().name().len();
    Edit {
        range: at..at,
        text: format!(" {name}=\"{value}\""),
    }
}

fn is_truck(t: &roxmltree::Node) -> bool {
    matches!(t.attribute("vClass"), Some("truck" | "trailer"))
}

fn probability(t: &roxmltree::Node) -> Result<f64, String> {
    match t.attribute("probability") {
        None => Ok(1.0),
        Some(p) => p
            .trim()
            .parse::<f64>()
            .ok()
            .filter(|x| x.is_finite() && *x >= 0.0)
            .ok_or_else(|| format!("vType {:?}: probability {p:?} is not a number >= 0", id(t))),
    }
}

fn id<'a>(t: &roxmltree::Node<'a, 'a>) -> &'a str {
    t.attribute("id").unwrap_or("?")
}

/// New probabilities: `share` split over the trucks (`vClass` truck or trailer) in proportion
/// to their own, the rest over the other types likewise.
fn truck_edits(types: &[roxmltree::Node], share: f64, edits: &mut Vec<Edit>) -> Result<(), String> {
    let mut sums = [0.0; 2];
    for t in types {
        sums[usize::from(is_truck(t))] += probability(t)?;
    }
    for (i, want, what) in [
        (1, share, "trucks (vClass truck or trailer)"),
        (0, 1.0 - share, "other types"),
    ] {
        if want > 0.0 && sums[i] <= 0.0 {
            return Err(format!(
                "a share of {want} needs {what} with a probability > 0; it has none"
            ));
        }
    }
    for t in types {
        let (want, sum) = if is_truck(t) {
            (share, sums[1])
        } else {
            (1.0 - share, sums[0])
        };
        let p = if sum > 0.0 {
            want * probability(t)? / sum
        } else {
            0.0
        };
        edits.push(set_attr(t, "probability", &p.to_string()));
    }
    Ok(())
}

/// The speed-factor deviation times `k`: the second parameter of `norm(...)`/`normc(...)` in
/// `speedFactor`, else `speedDev`.
fn spread_edit(t: &roxmltree::Node, k: f64) -> Result<Edit, String> {
    if let Some(a) = t.attributes().find(|a| a.name() == "speedFactor") {
        let v = a.value().trim();
        let call = ["normc(", "norm("].iter().find(|p| v.starts_with(**p));
        if let (Some(prefix), Some(inner)) = (call, v.strip_suffix(')')) {
            let mut params: Vec<String> = inner[prefix.len()..]
                .split(',')
                .map(|s| s.trim().to_owned())
                .collect();
            let dev = params
                .get(1)
                .and_then(|d| d.parse::<f64>().ok())
                .ok_or_else(|| format!("vType {:?}: speedFactor {v:?} has no deviation", id(t)))?;
            params[1] = (dev * k).to_string();
            return Ok(Edit {
                range: a.range_value(),
                text: format!("{prefix}{})", params.join(",")),
            });
        }
    }
    match t.attributes().find(|a| a.name() == "speedDev") {
        Some(a) => {
            let dev = a.value().trim().parse::<f64>().map_err(|_| {
                format!(
                    "vType {:?}: speedDev {:?} is not a number",
                    id(t),
                    a.value()
                )
            })?;
            Ok(Edit {
                range: a.range_value(),
                text: (dev * k).to_string(),
            })
        }
        None => Err(format!(
            "vType {:?} states no speed deviation (speedFactor=\"normc(mean,dev,lo,hi)\" or \
             speedDev); SUMO's implicit default is not scaled",
            id(t)
        )),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const TYPES: &str = r#"<additional>
    <vTypeDistribution id="traffic">
        <vType id="car" vClass="passenger" probability="0.85" sigma="0.5" speedFactor="normc(0.75,0.08,0.60,0.95)"/>
        <vType id="truck" vClass="truck" probability="0.15" sigma="0.4" speedFactor="normc(0.70,0.04,0.60,0.80)"/>
    </vTypeDistribution>
    <vType id="ego" sigma="0" speedFactor="1.0"/>
</additional>"#;

    fn attr(xml: &str, ty: &str, name: &str) -> String {
        let doc = roxmltree::Document::parse(xml).unwrap();
        let n = doc
            .descendants()
            .find(|n| n.attribute("id") == Some(ty))
            .unwrap();
        n.attribute(name).unwrap_or("").to_owned()
    }

    fn with(f: impl FnOnce(&mut Traffic)) -> Traffic {
        let mut t = Traffic::default();
        f(&mut t);
        t
    }

    #[test]
    fn each_setting_rewrites_its_attribute_and_leaves_the_ego() {
        let p = Path::new("v.add.xml");
        let t = with(|t| {
            t.truck_share = Some(0.4);
            t.sigma = Some(0.1);
            t.speed_spread = 2.0;
        });
        let out = rewrite(TYPES, p, &t).unwrap().unwrap();
        assert_eq!(attr(&out, "truck", "probability"), "0.4");
        assert_eq!(attr(&out, "car", "probability"), "0.6");
        assert_eq!(attr(&out, "car", "sigma"), "0.1");
        assert_eq!(
            attr(&out, "car", "speedFactor"),
            "normc(0.75,0.16,0.60,0.95)"
        );
        assert_eq!(
            attr(&out, "truck", "speedFactor"),
            "normc(0.70,0.08,0.60,0.80)"
        );
        assert_eq!(attr(&out, "ego", "sigma"), "0");
        assert_eq!(attr(&out, "ego", "speedFactor"), "1.0");
    }

    #[test]
    fn a_missing_attribute_is_added() {
        let xml = r#"<a><vTypeDistribution id="d"><vType id="c" speedDev="0.1"/><vType id="t" vClass="truck"/></vTypeDistribution></a>"#;
        let t = with(|t| t.sigma = Some(0.3));
        let out = rewrite(xml, Path::new("x"), &t).unwrap().unwrap();
        assert_eq!(attr(&out, "t", "sigma"), "0.3");
        let t = with(|t| t.truck_share = Some(0.25));
        let out = rewrite(xml, Path::new("x"), &t).unwrap().unwrap();
        assert_eq!(attr(&out, "t", "probability"), "0.25");
        assert_eq!(attr(&out, "c", "probability"), "0.75");
        let t = with(|t| t.speed_spread = 0.5);
        let e = rewrite(xml, Path::new("x"), &t).unwrap_err().to_string();
        assert!(
            e.contains("traffic.speed_spread") && e.contains("\"t\""),
            "{e}"
        );
    }

    #[test]
    fn a_share_without_trucks_is_refused_by_name() {
        let xml = r#"<a><vTypeDistribution id="d"><vType id="c"/></vTypeDistribution></a>"#;
        let t = with(|t| t.truck_share = Some(0.2));
        let e = rewrite(xml, Path::new("my.add.xml"), &t)
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("traffic.truck_share") && e.contains("my.add.xml"),
            "{e}"
        );
        // All cars is fine.
        let t = with(|t| t.truck_share = Some(0.0));
        rewrite(xml, Path::new("x"), &t).unwrap().unwrap();
    }

    #[test]
    fn a_file_without_distributions_is_left_alone() {
        assert!(rewrite(
            "<a><vType id=\"e\"/></a>",
            Path::new("x"),
            &with(|t| t.sigma = Some(0.0))
        )
        .unwrap()
        .is_none());
    }

    #[test]
    fn out_of_range_values_are_refused_by_field() {
        for (t, field) in [
            (with(|t| t.demand_scale = 0.0), "traffic.demand_scale"),
            (with(|t| t.demand_scale = 5.0), "traffic.demand_scale"),
            (with(|t| t.truck_share = Some(1.5)), "traffic.truck_share"),
            (with(|t| t.sigma = Some(-0.1)), "traffic.sigma"),
            (with(|t| t.speed_spread = f64::NAN), "traffic.speed_spread"),
        ] {
            assert_eq!(t.validate().unwrap_err().0, field);
        }
        Traffic::default().validate().unwrap();
    }

    #[test]
    fn the_default_adds_nothing() {
        assert!(sumo_args(&Traffic::default(), &[], &[]).unwrap().is_empty());
        let a = sumo_args(&with(|t| t.demand_scale = 0.5), &[], &[]).unwrap();
        assert_eq!(a, ["--scale", "0.5"]);
    }
}
