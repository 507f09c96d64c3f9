//! Stable-Baselines3 DQN models (the zip `model.save()` writes) as our checkpoints, so that
//! policies trained in highway-env (the paper's own, say) can be evaluated on SUMO traffic.
//!
//! The zip holds `data` (JSON: spaces, hyperparameters, policy keyword arguments) and
//! `policy.pth` (a PyTorch pickle of the policy's state dict: `q_net.q_net.{0,2,4}` and
//! `q_net_target.q_net.{0,2,4}` for an MLP of two hidden layers). Only what our DQN is can be
//! imported: an MLP with ReLU on a flattened 4-value observation and 5 discrete actions; any
//! other architecture is an error naming what differs. Everything read is untrusted.

use std::collections::{BTreeMap, HashMap};
use std::io::Read;
use std::path::Path;

use candle_core::{DType, Tensor};
use serde_json::Value;

use super::checkpoint::{save_checkpoint, CheckpointMeta};
use super::dqn::{Dqn, DqnConfig, N_ACTIONS};
pub use super::error::Sb3Error;
use super::error::TrainError;
use crate::env::observation::PAPER_FEATURES;
use crate::env::ObsMode;

/// The largest `data` and `policy.pth` entries read (SB3's are a few kB and about 0.5 MB for
/// the paper's network).
const MAX_DATA_BYTES: u64 = 16 << 20;
const MAX_POLICY_BYTES: u64 = 512 << 20;

/// What an import found, for the user and for `model.json`.
#[derive(Debug, Clone, PartialEq)]
pub struct Imported {
    pub hidden: Vec<usize>,
    pub num_timesteps: u64,
    pub sb3_version: Option<String>,
    pub has_target: bool,
}

fn err(path: &Path, detail: impl Into<String>) -> Sb3Error {
    Sb3Error {
        path: path.to_path_buf(),
        detail: detail.into(),
    }
}

/// Reads entry `name` of the archive, at most `max` bytes.
fn entry<R: Read + std::io::Seek>(
    zip: &mut zip::ZipArchive<R>,
    name: &str,
    max: u64,
    path: &Path,
) -> Result<Vec<u8>, Sb3Error> {
    let f = zip.by_name(name).map_err(|e| {
        err(
            path,
            format!("no `{name}` in the archive ({e}); expected a Stable-Baselines3 model.zip"),
        )
    })?;
    if f.size() > max {
        return Err(err(
            path,
            format!("`{name}` is {} bytes, more than {max}", f.size()),
        ));
    }
    let mut out = Vec::new();
    f.take(max)
        .read_to_end(&mut out)
        .map_err(|e| err(path, format!("reading `{name}`: {e}")))?;
    Ok(out)
}

/// SB3 writes a space's `_shape` as a list and `n` as a string.
fn json_usize(v: Option<&Value>) -> Option<usize> {
    match v? {
        Value::Number(n) => n.as_u64().map(|n| n as usize),
        Value::String(s) => s.trim().parse().ok(),
        _ => None,
    }
}

/// Checks what `data` says: a DQN policy, a 4-value box, 5 actions, ReLU.
fn check_data(data: &Value, path: &Path) -> Result<(), Sb3Error> {
    let module = data
        .pointer("/policy_class/__module__")
        .and_then(Value::as_str)
        .unwrap_or("");
    if !module.contains("dqn") {
        return Err(err(
            path,
            format!("policy_class is from {module:?}; expected a DQN policy (stable_baselines3.dqn.policies)"),
        ));
    }
    let shape: Option<Vec<usize>> = data
        .pointer("/observation_space/_shape")
        .and_then(Value::as_array)
        .and_then(|a| a.iter().map(|v| json_usize(Some(v))).collect());
    match shape {
        Some(s) if s.iter().product::<usize>() == PAPER_FEATURES => {}
        other => {
            return Err(err(
                path,
                format!(
                    "observation_space shape {other:?}; expected {PAPER_FEATURES} values \
                     ([speed, TTC left, TTC current, TTC right], e.g. (4, 1) as the authors')"
                ),
            ))
        }
    }
    let n = json_usize(data.pointer("/action_space/n"));
    if n != Some(N_ACTIONS) {
        return Err(err(
            path,
            format!("action_space n = {n:?}; expected Discrete({N_ACTIONS})"),
        ));
    }
    if let Some(act) = data.pointer("/policy_kwargs/activation_fn") {
        let text = act.to_string();
        if !text.contains("ReLU") {
            return Err(err(
                path,
                format!(
                    "policy_kwargs.activation_fn is {text}; only ReLU (SB3's default) is supported"
                ),
            ));
        }
    }
    Ok(())
}

/// The Linear layers of `prefix` (`q_net.q_net` or `q_net_target.q_net`) in order, as
/// (weight, bias); checks they chain from 4 inputs to 5 outputs.
fn layers(
    t: &HashMap<String, Tensor>,
    prefix: &str,
    path: &Path,
) -> Result<Vec<(Tensor, Tensor)>, Sb3Error> {
    let mut out = Vec::new();
    let mut width = PAPER_FEATURES;
    for (idx, (w, b)) in layer_tensors(t, prefix, path)? {
        let (Some(w), Some(b)) = (w, b) else {
            return Err(err(
                path,
                format!("{prefix}.{idx} lacks its weight or bias"),
            ));
        };
        let dims = w.dims().to_vec();
        if dims.len() != 2 || dims[1] != width || b.dims() != [dims[0]] {
            return Err(err(
                path,
                format!(
                    "{prefix}.{idx}: weight {:?}, bias {:?}; expected a Linear layer from {width} inputs",
                    w.dims(),
                    b.dims()
                ),
            ));
        }
        width = dims[0];
        out.push((w, b));
    }
    if out.is_empty() {
        return Err(err(
            path,
            format!("no {prefix}.* tensors in policy.pth; expected an SB3 DQN MlpPolicy"),
        ));
    }
    if width != N_ACTIONS {
        return Err(err(
            path,
            format!("{prefix} ends in {width} outputs; expected {N_ACTIONS} (the meta-actions)"),
        ));
    }
    Ok(out)
}

/// Each layer's weight and bias as found, by layer index.
type LayerSlots = BTreeMap<usize, (Option<Tensor>, Option<Tensor>)>;

/// The tensors named `<prefix>.<index>.weight|bias`, by layer index; any other name under
/// `prefix` is an error.
fn layer_tensors(
    t: &HashMap<String, Tensor>,
    prefix: &str,
    path: &Path,
) -> Result<LayerSlots, Sb3Error> {
    let mut found = LayerSlots::new();
    for (name, tensor) in t {
        let Some(rest) = name.strip_prefix(prefix).and_then(|r| r.strip_prefix('.')) else {
            continue;
        };
        let (idx, kind) = rest
            .split_once('.')
            .ok_or_else(|| err(path, format!("unexpected tensor {name}")))?;
        let idx: usize = idx.parse().map_err(|_| {
            err(
                path,
                format!("unexpected tensor {name}: not a Sequential layer"),
            )
        })?;
        let slot = found.entry(idx).or_default();
        match kind {
            "weight" => slot.0 = Some(tensor.clone()),
            "bias" => slot.1 = Some(tensor.clone()),
            _ => return Err(err(path, format!("unexpected tensor {name}"))),
        }
    }
    Ok(found)
}

/// The tensors of `policy.pth`, read by candle's PyTorch pickle reader from a temporary copy.
fn policy_tensors(bytes: &[u8], path: &Path) -> Result<HashMap<String, Tensor>, Sb3Error> {
    let tmp = tempfile::NamedTempFile::new()
        .map_err(|e| err(path, format!("cannot make a temporary file: {e}")))?;
    std::fs::write(tmp.path(), bytes)
        .map_err(|e| err(path, format!("cannot write a temporary file: {e}")))?;
    // The pickle reader is a third party's parser of untrusted bytes: a panic in it is
    // reported as a broken file, not as ours.
    let tmp_path = tmp.path().to_path_buf();
    let read = std::panic::catch_unwind(move || candle_core::pickle::read_all(&tmp_path));
    let tensors = match read {
        Ok(Ok(t)) => t,
        Ok(Err(e)) => {
            return Err(err(
                path,
                format!("policy.pth is not a readable PyTorch file: {e}"),
            ))
        }
        Err(_) => return Err(err(path, "policy.pth is not a readable PyTorch file")),
    };
    let mut out = HashMap::new();
    for (name, t) in tensors {
        let t = match t.dtype() {
            DType::F32 => t,
            DType::F64 | DType::F16 | DType::BF16 => t
                .to_dtype(DType::F32)
                .map_err(|e| err(path, format!("{name}: {e}")))?,
            other => return Err(err(path, format!("{name} is {other:?}; expected floats"))),
        };
        out.insert(name, t);
    }
    Ok(out)
}

/// Reads the SB3 DQN zip at `zip_path` and writes our checkpoint into `out`
/// (`model.safetensors` and `model.json`), for `obs_mode` (the authors': paper).
pub fn import(zip_path: &Path, out: &Path, obs_mode: ObsMode) -> Result<Imported, TrainError> {
    let path = zip_path;
    let model = read_model(path)?;
    let nets = networks(&model.tensors, path)?;
    let cfg = DqnConfig {
        hidden: nets.hidden.clone(),
        ..DqnConfig::default()
    };
    let mut dqn = Dqn::new(cfg.clone())?;
    dqn.load_tensors(&nets.named, path)?;
    let meta = checkpoint_meta(&model.data, cfg, obs_mode, path);
    save_checkpoint(out, &dqn, &meta)?;
    Ok(Imported {
        hidden: nets.hidden,
        num_timesteps: meta.steps,
        sb3_version: model.sb3_version,
        has_target: nets.has_target,
    })
}

/// What a model zip holds: `data` (checked), the SB3 version, the tensors of `policy.pth`.
struct Model {
    data: Value,
    sb3_version: Option<String>,
    tensors: HashMap<String, Tensor>,
}

fn read_model(path: &Path) -> Result<Model, Sb3Error> {
    let file = std::fs::File::open(path).map_err(|e| err(path, format!("cannot open: {e}")))?;
    let mut zip = zip::ZipArchive::new(std::io::BufReader::new(file)).map_err(|e| {
        err(
            path,
            format!("not a zip archive ({e}); expected a Stable-Baselines3 model.zip"),
        )
    })?;
    let data = entry(&mut zip, "data", MAX_DATA_BYTES, path)?;
    let data: Value =
        serde_json::from_slice(&data).map_err(|e| err(path, format!("`data` is not JSON: {e}")))?;
    check_data(&data, path)?;
    let sb3_version = entry(&mut zip, "_stable_baselines3_version", 64, path)
        .ok()
        .map(|v| String::from_utf8_lossy(&v).trim().to_owned());
    let policy = entry(&mut zip, "policy.pth", MAX_POLICY_BYTES, path)?;
    Ok(Model {
        data,
        sb3_version,
        tensors: policy_tensors(&policy, path)?,
    })
}

/// The model's networks as our checkpoint's named tensors.
struct Networks {
    hidden: Vec<usize>,
    /// `q.<layer>.weight|bias`, and `target.<layer>...` when the model has a target network.
    named: HashMap<String, Tensor>,
    has_target: bool,
}

fn networks(tensors: &HashMap<String, Tensor>, path: &Path) -> Result<Networks, Sb3Error> {
    let online = layers(tensors, "q_net.q_net", path)?;
    let target = tensors
        .keys()
        .any(|k| k.starts_with("q_net_target."))
        .then(|| layers(tensors, "q_net_target.q_net", path))
        .transpose()?;
    if let Some(t) = &target {
        if t.iter()
            .map(|(w, _)| w.dims().to_vec())
            .ne(online.iter().map(|(w, _)| w.dims().to_vec()))
        {
            return Err(err(path, "q_net_target differs in shape from q_net"));
        }
    }
    let hidden: Vec<usize> = online[..online.len() - 1]
        .iter()
        .map(|(w, _)| w.dims()[0])
        .collect();
    let mut named = HashMap::new();
    for (prefix, net) in [("q", Some(&online)), ("target", target.as_ref())] {
        for (i, (w, b)) in net.into_iter().flatten().enumerate() {
            named.insert(format!("{prefix}.{i}.weight"), w.clone());
            named.insert(format!("{prefix}.{i}.bias"), b.clone());
        }
    }
    Ok(Networks {
        hidden,
        named,
        has_target: target.is_some(),
    })
}

/// `model.json` for the imported model: SB3's counters from `data`, our defaults for the
/// hyperparameters it does not carry.
fn checkpoint_meta(
    data: &Value,
    config: DqnConfig,
    obs_mode: ObsMode,
    path: &Path,
) -> CheckpointMeta {
    let count = |key: &str| data.get(key).and_then(Value::as_u64);
    let num_timesteps = count("num_timesteps").unwrap_or(0);
    let name = path
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    CheckpointMeta {
        steps: num_timesteps,
        total_steps: count("_total_timesteps").unwrap_or(num_timesteps),
        gradient_steps: count("_n_updates").unwrap_or(0),
        episodes: count("_episode_num").unwrap_or(0),
        ..CheckpointMeta::new(config, obs_mode, format!("sb3:{name}"))
    }
}
