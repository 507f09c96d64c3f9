//! A persistent cache of LLM answers in SQLite, keyed on everything that determines an answer:
//! backend, model, decoding parameters, reading mode and the rendered prompt. WAL mode and a
//! busy timeout make it safe for several processes (a sweep's workers) at once; an answer is
//! written in one statement, so a run that dies leaves the cache consistent.

use std::path::{Path, PathBuf};
use std::time::Duration;

use rusqlite::{params, Connection, OptionalExtension};

#[derive(Debug, thiserror::Error)]
#[error("LLM cache {path}: {error}")]
pub struct CacheError {
    pub path: PathBuf,
    pub error: rusqlite::Error,
}

pub struct AnswerCache {
    conn: Connection,
    path: PathBuf,
    pub hits: u64,
    pub misses: u64,
}

impl AnswerCache {
    pub fn open(path: &Path) -> Result<Self, CacheError> {
        let err = |error| CacheError {
            path: path.to_path_buf(),
            error,
        };
        if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
            let _ = std::fs::create_dir_all(dir);
        }
        let conn = Connection::open(path).map_err(err)?;
        conn.busy_timeout(Duration::from_secs(30)).map_err(err)?;
        conn.pragma_update(None, "journal_mode", "WAL")
            .map_err(err)?;
        conn.execute_batch(
            "CREATE TABLE IF NOT EXISTS answers (
                 key TEXT PRIMARY KEY,
                 value TEXT NOT NULL
             );",
        )
        .map_err(err)?;
        Ok(AnswerCache {
            conn,
            path: path.to_path_buf(),
            hits: 0,
            misses: 0,
        })
    }

    pub fn path(&self) -> &Path {
        &self.path
    }

    /// The cached answer for `key`, counting a hit or a miss.
    pub fn get(&mut self, key: &str) -> Result<Option<String>, CacheError> {
        let v: Option<String> = self
            .conn
            .query_row(
                "SELECT value FROM answers WHERE key = ?1",
                params![key],
                |r| r.get(0),
            )
            .optional()
            .map_err(|error| CacheError {
                path: self.path.clone(),
                error,
            })?;
        if v.is_some() {
            self.hits += 1;
        } else {
            self.misses += 1;
        }
        Ok(v)
    }

    pub fn put(&mut self, key: &str, value: &str) -> Result<(), CacheError> {
        self.conn
            .execute(
                "INSERT OR REPLACE INTO answers (key, value) VALUES (?1, ?2)",
                params![key, value],
            )
            .map(|_| ())
            .map_err(|error| CacheError {
                path: self.path.clone(),
                error,
            })
    }

    /// The number of answers stored.
    pub fn len(&self) -> Result<u64, CacheError> {
        self.conn
            .query_row("SELECT COUNT(*) FROM answers", [], |r| r.get::<_, i64>(0))
            .map(|n| n.max(0) as u64)
            .map_err(|error| CacheError {
                path: self.path.clone(),
                error,
            })
    }

    pub fn is_empty(&self) -> Result<bool, CacheError> {
        Ok(self.len()? == 0)
    }

    pub fn hit_rate(&self) -> f64 {
        let n = self.hits + self.misses;
        if n == 0 {
            0.0
        } else {
            self.hits as f64 / n as f64
        }
    }
}

/// The cache key of a request.
pub fn key(backend: &str, model: &str, decoding: &str, mode: &str, prompt: &str) -> String {
    // Lengths first, so no field can run into the next.
    format!(
        "{}:{backend}|{}:{model}|{}:{decoding}|{}:{mode}|{prompt}",
        backend.len(),
        model.len(),
        decoding.len(),
        mode.len()
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn answers_persist_and_are_shared_between_connections() {
        let d = tempfile::tempdir().unwrap();
        let p = d.path().join("c.sqlite");
        let k = key("openai", "m", "t0", "text", "prompt");
        {
            let mut c = AnswerCache::open(&p).unwrap();
            assert_eq!(c.get(&k).unwrap(), None);
            c.put(&k, "3").unwrap();
            assert_eq!(c.get(&k).unwrap().as_deref(), Some("3"));
            assert_eq!((c.hits, c.misses), (1, 1));
        }
        let mut a = AnswerCache::open(&p).unwrap();
        let mut b = AnswerCache::open(&p).unwrap();
        assert_eq!(a.get(&k).unwrap().as_deref(), Some("3"));
        b.put("other", "x").unwrap();
        assert_eq!(a.get("other").unwrap().as_deref(), Some("x"));
        assert_ne!(key("a", "bc", "", "", ""), key("ab", "c", "", "", ""));
    }
}
