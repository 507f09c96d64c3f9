//! The paper's two prompts as templates with named placeholders (`{ego_speed}`, ...), checked
//! when loaded: a template that uses an unknown placeholder, or leaves out a required one, is
//! rejected with the placeholder's name. Values are formatted as the authors did (`%.1f`).

use std::path::{Path, PathBuf};

use crate::env::{Action, Observation};

#[derive(Debug, thiserror::Error, PartialEq)]
pub enum PromptError {
    #[error("cannot read {path}: {detail}")]
    Read { path: PathBuf, detail: String },
    #[error("{path}: unknown placeholder {{{name}}}; this template may use {allowed}")]
    Unknown {
        path: PathBuf,
        name: String,
        allowed: String,
    },
    #[error("{path}: placeholder {{{name}}} is missing; the template must use {required}")]
    Missing {
        path: PathBuf,
        name: String,
        required: String,
    },
    #[error("{path}: unclosed '{{' at byte {at} (write '{{{{' for a literal brace)")]
    Unclosed { path: PathBuf, at: usize },
}

/// Which prompt a template is, and so which placeholders it takes.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PromptKind {
    /// LLM-only policy: the observation.
    Action,
    /// Reward shaping: speed and current-lane TTC before and after, and the action's name.
    Shaping,
}

impl PromptKind {
    pub fn placeholders(self) -> &'static [&'static str] {
        match self {
            PromptKind::Action => &["ego_speed", "left_ttc", "current_ttc", "right_ttc"],
            PromptKind::Shaping => &["prev_speed", "prev_ttc", "action", "new_speed", "new_ttc"],
        }
    }

    pub fn file_name(self) -> &'static str {
        match self {
            PromptKind::Action => "action.txt",
            PromptKind::Shaping => "shaping.txt",
        }
    }
}

#[derive(Debug, Clone, PartialEq)]
enum Piece {
    Text(String),
    Slot(usize),
}

/// A parsed, validated template.
#[derive(Debug, Clone, PartialEq)]
pub struct Template {
    pub kind: PromptKind,
    pub source: PathBuf,
    pieces: Vec<Piece>,
}

impl Template {
    /// Parses `text`; `{name}` is a placeholder, `{{` and `}}` are literal braces.
    pub fn parse(kind: PromptKind, text: &str, source: &Path) -> Result<Template, PromptError> {
        let names = kind.placeholders();
        let mut pieces = Vec::new();
        let mut used = vec![false; names.len()];
        let mut lit = String::new();
        let mut chars = text.char_indices().peekable();
        while let Some((i, c)) = chars.next() {
            match c {
                '{' if chars.peek().map(|p| p.1) == Some('{') => {
                    chars.next();
                    lit.push('{');
                }
                '}' if chars.peek().map(|p| p.1) == Some('}') => {
                    chars.next();
                    lit.push('}');
                }
                '{' => {
                    let rest = &text[i + 1..];
                    let Some(end) = rest.find('}') else {
                        return Err(PromptError::Unclosed {
                            path: source.to_path_buf(),
                            at: i,
                        });
                    };
                    let name = rest[..end].trim();
                    let Some(k) = names.iter().position(|n| *n == name) else {
                        return Err(PromptError::Unknown {
                            path: source.to_path_buf(),
                            name: name.to_owned(),
                            allowed: list(names),
                        });
                    };
                    used[k] = true;
                    if !lit.is_empty() {
                        pieces.push(Piece::Text(std::mem::take(&mut lit)));
                    }
                    pieces.push(Piece::Slot(k));
                    // Skip the placeholder's characters.
                    for _ in 0..rest[..=end].chars().count() {
                        chars.next();
                    }
                }
                c => lit.push(c),
            }
        }
        if !lit.is_empty() {
            pieces.push(Piece::Text(lit));
        }
        if let Some(k) = used.iter().position(|u| !u) {
            return Err(PromptError::Missing {
                path: source.to_path_buf(),
                name: names[k].to_owned(),
                required: list(names),
            });
        }
        Ok(Template {
            kind,
            source: source.to_path_buf(),
            pieces,
        })
    }

    /// Loads `<dir>/action.txt` or `<dir>/shaping.txt`.
    pub fn load(kind: PromptKind, dir: &Path) -> Result<Template, PromptError> {
        let path = dir.join(kind.file_name());
        let text = std::fs::read_to_string(&path).map_err(|e| PromptError::Read {
            path: path.clone(),
            detail: e.to_string(),
        })?;
        Template::parse(kind, &text, &path)
    }

    /// Fills the placeholders with `values`, in the order of [`PromptKind::placeholders`].
    pub fn render(&self, values: &[String]) -> String {
        let mut out = String::new();
        for p in &self.pieces {
            match p {
                Piece::Text(t) => out.push_str(t),
                Piece::Slot(k) => out.push_str(values.get(*k).map_or("", String::as_str)),
            }
        }
        out
    }
}

fn list(names: &[&str]) -> String {
    names
        .iter()
        .map(|n| format!("{{{n}}}"))
        .collect::<Vec<_>>()
        .join(", ")
}

/// The authors' `%.1f`.
pub fn fmt1(v: f64) -> String {
    format!("{v:.1}")
}

/// The action prompt for an observation.
pub fn action_prompt(t: &Template, obs: &Observation) -> String {
    t.render(&[
        fmt1(obs.speed),
        fmt1(obs.ttc[0]),
        fmt1(obs.ttc[1]),
        fmt1(obs.ttc[2]),
    ])
}

/// The shaping prompt for a transition (speed and current-lane TTC before and after).
pub fn shaping_prompt(
    t: &Template,
    before: &Observation,
    action: Action,
    after: &Observation,
) -> String {
    t.render(&[
        fmt1(before.speed),
        fmt1(before.ttc[1]),
        action.name().to_owned(),
        fmt1(after.speed),
        fmt1(after.ttc[1]),
    ])
}

#[cfg(test)]
mod tests {
    use super::*;

    fn shipped(kind: PromptKind) -> Template {
        Template::load(kind, &Path::new(env!("CARGO_MANIFEST_DIR")).join("prompts")).unwrap()
    }

    #[test]
    fn the_shipped_prompts_render_like_the_authors() {
        let obs = Observation {
            speed: 25.0,
            ttc: [1.0, 4.0, 10.0],
            lanes: None,
        };
        let p = action_prompt(&shipped(PromptKind::Action), &obs);
        assert!(p.contains("- Speed: 25.0 m/s\n- Left lane TTC: 1.0 s\n- Center lane TTC: 4.0 s\n- Right lane TTC: 10.0 s"), "{p}");
        assert!(p.starts_with("You are controlling an autonomous vehicle. Prioritize safety first"));
        assert!(p.contains("Respond with only the action number (0-4)."));
        let after = Observation {
            speed: 30.0,
            ttc: [1.0, 2.5, 10.0],
            lanes: None,
        };
        let s = shaping_prompt(&shipped(PromptKind::Shaping), &obs, Action::Faster, &after);
        assert!(
            s.contains("--- BEFORE ACTION ---\n- Ego speed: 25.0 m/s\n- Current lane TTC: 4.0 s"),
            "{s}"
        );
        assert!(s.contains("--- ACTION TAKEN ---\n- FASTER"), "{s}");
        assert!(
            s.contains("--- AFTER ACTION ---\n- Ego speed: 30.0 m/s\n- Current lane TTC: 2.5 s"),
            "{s}"
        );
        assert!(s.ends_with("Respond with only the numeric score.\n"));
    }

    #[test]
    fn bad_templates_name_the_placeholder() {
        let p = Path::new("mine/action.txt");
        let e = Template::parse(
            PromptKind::Action,
            "{ego_speed} {left_ttc} {current_ttc} {right_ttc} {speed}",
            p,
        )
        .unwrap_err();
        assert!(
            matches!(&e, PromptError::Unknown { name, .. } if name == "speed"),
            "{e}"
        );
        assert!(e.to_string().contains("mine/action.txt") && e.to_string().contains("{ego_speed}"));
        let e = Template::parse(
            PromptKind::Action,
            "{ego_speed} {left_ttc} {current_ttc}",
            p,
        )
        .unwrap_err();
        assert!(
            matches!(&e, PromptError::Missing { name, .. } if name == "right_ttc"),
            "{e}"
        );
        let e = Template::parse(PromptKind::Shaping, "{prev_speed", p).unwrap_err();
        assert!(matches!(e, PromptError::Unclosed { .. }));
        let t = Template::parse(
            PromptKind::Action,
            "{{json}} {ego_speed}/{left_ttc}/{current_ttc}/{right_ttc}",
            p,
        )
        .unwrap();
        assert_eq!(
            t.render(&["1.0".into(), "2.0".into(), "3.0".into(), "4.0".into()]),
            "{json} 1.0/2.0/3.0/4.0"
        );
    }

    #[test]
    fn values_use_one_decimal() {
        assert_eq!(fmt1(25.0), "25.0");
        assert_eq!(fmt1(7.25), "7.2");
        assert_eq!(fmt1(9.96), "10.0");
    }
}
