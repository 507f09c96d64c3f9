//! Everything about talking to LLMs: prompt templates ([`prompt`]) and reading their answers
//! ([`parse`]). Backends (Ollama, OpenAI-compatible servers), the answer cache and concurrent
//! scoring build on these.

pub mod cache;
pub mod cached;
pub mod client;
pub mod parse;
pub mod prompt;
