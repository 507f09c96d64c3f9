//! Enums written by name in text that is not the command line (the Python package's
//! arguments, a run's `config.toml`): each variant's name and the variant of a name.

/// An enum whose every variant has one name, the one its command-line flag takes.
pub trait Named: Copy + 'static {
    /// Every variant, in the order their names are listed.
    const ALL: &'static [Self];

    fn name(self) -> &'static str;

    /// The variant called exactly `name`.
    fn from_name(name: &str) -> Option<Self> {
        Self::ALL.iter().copied().find(|v| v.name() == name)
    }

    /// Every variant's name, in order.
    fn names() -> Vec<&'static str> {
        Self::ALL.iter().map(|v| v.name()).collect()
    }
}
