//! SUMO's lane permissions: which vehicle classes may use a lane (`allow` / `disallow` on a
//! network's `<lane>`), read from the net file, and whether the ego's class may. A lane its
//! class may not use is no lane for the ego: a median marked `disallow="all"`, a bus lane, an
//! OpenStreetMap import's hard shoulder. Pure data, no SUMO.

/// A lane's permissions as the network states them.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub enum Access {
    /// Neither attribute: every class.
    #[default]
    All,
    /// `allow="a b"`: only these classes (`all` among them: every class).
    Allow(Vec<String>),
    /// `disallow="a b"`: every class but these (`all` among them: none).
    Disallow(Vec<String>),
}

/// SUMO's class that may use every lane whatever the lane says.
const IGNORING: &str = "ignoring";

impl Access {
    /// From a `<lane>`'s attribute values; `allow` wins where a net states both, as in SUMO.
    pub fn from_attributes(allow: Option<&str>, disallow: Option<&str>) -> Access {
        let list = |s: &str| s.split_whitespace().map(str::to_owned).collect();
        match (allow, disallow) {
            (Some(a), _) => Access::Allow(list(a)),
            (None, Some(d)) => Access::Disallow(list(d)),
            (None, None) => Access::All,
        }
    }

    /// Whether a vehicle of SUMO class `vclass` may drive on the lane.
    pub fn permits(&self, vclass: &str) -> bool {
        let named = |l: &[String]| l.iter().any(|c| c == vclass || c == "all");
        vclass == IGNORING
            || match self {
                Access::All => true,
                Access::Allow(l) => named(l),
                Access::Disallow(l) => !named(l),
            }
    }
}

/// SUMO's default vehicle class, that of a type which names none.
pub const DEFAULT_VCLASS: &str = "passenger";

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn allow_and_disallow_read_as_sumo_reads_them() {
        let a = |allow, disallow| Access::from_attributes(allow, disallow);
        assert!(a(None, None).permits("passenger"));
        assert!(!a(None, Some("all")).permits("passenger"));
        assert!(!a(None, Some("truck passenger")).permits("passenger"));
        assert!(a(None, Some("truck bus")).permits("passenger"));
        assert!(!a(Some("bus emergency"), None).permits("passenger"));
        assert!(a(Some("bus passenger"), None).permits("passenger"));
        assert!(a(Some("all"), None).permits("truck"));
        assert!(a(Some("bus"), Some("passenger bus")).permits("bus"));
        assert!(a(None, Some("all")).permits("ignoring"));
    }
}
