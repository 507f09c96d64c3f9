//! The values the enum flags take. Each is the CLI's own copy of a library enum, so the
//! library's layers know nothing of clap: a variant's doc comment here is the help of its
//! value (it must read as the `--help` text always has), and `From` maps it onto the
//! library's enum both ways, so a variant added on one side only stops the build.

/// Declares a flag's value enum and its mapping onto the library enum `$lib` with the same
/// variants.
macro_rules! flag_values {
    (
        $(#[$meta:meta])*
        $name:ident => $lib:ty {
            $($(#[$vmeta:meta])* $variant:ident,)+
        }
    ) => {
        $(#[$meta])*
        #[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
        pub enum $name {
            $($(#[$vmeta])* $variant,)+
        }

        impl From<$name> for $lib {
            fn from(v: $name) -> Self {
                match v {
                    $($name::$variant => <$lib>::$variant,)+
                }
            }
        }

        impl From<$lib> for $name {
            fn from(v: $lib) -> Self {
                match v {
                    $(<$lib>::$variant => $name::$variant,)+
                }
            }
        }
    };
}

flag_values! {
    /// `--agent`.
    AgentKind => crate::run::AgentKind {
        /// DQN trained on the training net (the paper's RL-only agent).
        Rl,
        /// Always IDLE (keep lane, keep 25 m/s).
        Idle,
        /// Uniformly random meta-actions.
        Random,
        /// SUMO's own driver: the ego's vType models with SUMO's default modes (the ceiling).
        Sumo,
        /// The LLM picks the action from the paper's prompt (no training).
        Llm,
        /// DQN trained with rewards shaped by an LLM's score of each transition (hybrid).
        Shaped,
    }
}

flag_values! {
    /// `--profile`.
    Profile => crate::run::Profile {
        /// Ours (see the README's Differences table).
        Default,
        /// The paper's protocol wherever a flag gives it: highway-env's TTC observation, fresh
        /// traffic every training episode, the authors' reading of LLM answers with no token
        /// cap, LLM scores in the replay buffer before the next step. Flags given explicitly win.
        Paper,
    }
}

flag_values! {
    /// `--backend`.
    Backend => crate::sim::Backend {
        /// SUMO as a child process over our TraCI client (TCP).
        Traci,
        /// SUMO inside this process through libsumo (builds with `--features libsumo`).
        Libsumo,
    }
}

flag_values! {
    /// `--llm-mode`.
    ReadMode => crate::agent::llm_policy::ReadMode {
        /// The authors' reading: the whole answer, stripped, as one number (Python's `int()` for
        /// actions, `float()` for scores), else IDLE / 0; no token cap.
        Paper,
        /// Lenient: a single digit 0..4 (a trailing period allowed) for actions, the first number
        /// in the text for scores, else IDLE / 0; answers capped at 8 tokens.
        Text,
        /// The most likely of the answers "0".."4" by token log-probability (no parse failures).
        Logprobs,
    }
}

flag_values! {
    /// `--on-llm-error`.
    OnLlmError => crate::llm::cached::OnLlmError {
        /// Stop the run (a training run saves its checkpoint first).
        Stop,
        /// Use the fallback answer (IDLE, score 0) and count it.
        Fallback,
    }
}

flag_values! {
    /// `--llm-constraint`.
    Constraint => crate::llm::client::Constraint {
        /// Free text, parsed afterwards (the paper's).
        None,
        /// A JSON schema for an integer in the answer's range: `response_format` on
        /// OpenAI-compatible servers, `format` on Ollama.
        JsonSchema,
        /// A GBNF grammar (llama.cpp's server only, `openai:` backend).
        Grammar,
    }
}

/// `--llm-decoding`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum LlmDecoding {
    /// Temperature 0 and `--seed`, answers cached and reused.
    Deterministic,
    /// The model's own sampling defaults (no temperature or seed sent), a fresh sample per
    /// call, the cache not read: the authors' decoding.
    Sampled,
}

flag_values! {
    /// `--scheme`.
    Scheme => crate::agent::shaping::Scheme {
        /// `r + 0.1 s`
        Dense,
        /// `(r + 0.1 s) / 2`
        Averaged,
        /// `(r + 0.5 (s - 5) / 5 + 0.5) / 2`: centred at 5, k = 0.5, rescaled to [0, 1].
        Centered,
    }
}

flag_values! {
    /// `--train-resets`.
    TrainResets => crate::agent::train::TrainResets {
        /// Keep the traffic running and re-insert the ego (no warm-up per episode).
        Continue,
        /// Fresh warmed-up traffic every episode (like highway-env's random placements; costs
        /// one warm-up per episode), from seeds that evaluation never uses (`training_seed`;
        /// default).
        Seeded,
    }
}

flag_values! {
    /// `--obs-mode`.
    ObsMode => crate::env::ObsMode {
        /// highway-env's TTC grid as the authors decoded it: the ego's target speed against every
        /// vehicle closing on it (ahead or behind, any lane), three collision points each, TTC =
        /// first occupied 1 s bin + 1; speed rounded (see `env/ttc_grid.rs`).
        Paper,
        /// Our geometric per-lane TTC (gaps bumper to bumper, the ego's actual speed, followers
        /// only on the side lanes), quantised like the authors' decoder; speed rounded.
        Geometric,
        /// The geometric TTC and the speed, continuous.
        Exact,
    }
}

flag_values! {
    /// `--ego-start`; its values have no help of their own, so `--help` lists them on one line.
    StartKind => crate::env::StartKind {
        Main,
        Ramp,
    }
}

/// What `--record` adds to an evaluation's files.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum RecordKind {
    Neighbours,
}

#[cfg(test)]
mod tests {
    use clap::ValueEnum;

    use crate::named::Named;

    /// The flag's value names are the ones the Python package and `config.toml` are read
    /// with (the library's `Named`), variant by variant.
    fn same_names<C: ValueEnum + Into<L>, L: Named>() {
        let flags: Vec<String> = C::value_variants()
            .iter()
            .map(|v| v.to_possible_value().unwrap().get_name().to_owned())
            .collect();
        let mapped: Vec<&str> = C::value_variants()
            .iter()
            .map(|v| Into::<L>::into(v.clone()).name())
            .collect();
        assert_eq!(flags, mapped);
        assert_eq!(mapped, L::names());
    }

    #[test]
    fn named_enums_take_the_flags_names() {
        same_names::<super::Backend, crate::sim::Backend>();
        same_names::<super::StartKind, crate::env::StartKind>();
        same_names::<super::ObsMode, crate::env::ObsMode>();
    }
}
