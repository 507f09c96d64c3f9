//! Requests and replies: which command was sent, what its reply must look like, and the
//! pure parsing of a reply message into typed results. Still no I/O.

use super::codec::{read_command, read_status, Command, DecodeError, Reader, Value, Writer};
use super::constants as tc;
use super::error::TraciError;

/// What shape of reply a request expects after its status.
#[derive(Debug, Clone, PartialEq)]
pub enum Expect {
    /// Only a status (set commands, close, filters, ...).
    Status,
    /// A getter's response command: `id + 0x10, var, object id, typed value`.
    Value {
        get_cmd: u8,
        var: u8,
        object: String,
    },
    /// `getVersion`: `api version int, version string`.
    Version,
    /// `simulationStep`: `int n` and n subscription responses.
    Step,
    /// A (variable or context) subscription with at least one variable answers with its
    /// first results; with none it answers with the status only.
    Subscription {
        sub_cmd: u8,
        object: String,
        has_vars: bool,
    },
}

/// One command with the shape of its reply.
#[derive(Debug, Clone, PartialEq)]
pub struct Request {
    pub command: Command,
    pub expect: Expect,
}

/// A parsed reply to one request.
#[derive(Debug, Clone, PartialEq)]
pub enum Reply {
    Ok,
    Value(Value),
    Version { api: i32, sumo: String },
    Step(Vec<SubscriptionResponse>),
    Subscribed(Option<SubscriptionResponse>),
}

/// One variable of a subscription result; SUMO reports per-variable failures as text.
#[derive(Debug, Clone, PartialEq)]
pub struct VarResult {
    pub var: u8,
    pub value: Result<Value, String>,
}

/// A subscription's results for one step.
#[derive(Debug, Clone, PartialEq)]
pub enum SubscriptionResponse {
    Variable {
        response: u8,
        object: String,
        vars: Vec<VarResult>,
    },
    Context {
        response: u8,
        object: String,
        domain: u8,
        objects: Vec<(String, Vec<VarResult>)>,
    },
}

impl SubscriptionResponse {
    pub fn object(&self) -> &str {
        match self {
            SubscriptionResponse::Variable { object, .. }
            | SubscriptionResponse::Context { object, .. } => object,
        }
    }

    pub fn response(&self) -> u8 {
        match self {
            SubscriptionResponse::Variable { response, .. }
            | SubscriptionResponse::Context { response, .. } => *response,
        }
    }
}

/// Variable-subscription response ids, as SUMO's Python client classifies them.
pub fn is_variable_response(response: u8) -> bool {
    (0xe0..=0xef).contains(&response) || (0x64..=0x6b).contains(&response)
}

/// The get command whose value layout a subscription response uses.
fn get_domain_of_variable_response(response: u8) -> u8 {
    // 0xe4 (vehicle variable response) - 0x10 = 0xd4 (subscribe) - 0x30 = 0xa4 (get).
    response.wrapping_sub(0x40)
}

fn read_var_results(
    r: &mut Reader<'_>,
    domain: u8,
    n: usize,
    out: &mut Vec<VarResult>,
) -> Result<(), DecodeError> {
    for _ in 0..n {
        let var = r.u8()?;
        let status = r.u8()?;
        let value = if status == tc::RTYPE_OK {
            Ok(r.var_value(domain, var)?)
        } else {
            match r.value()? {
                Value::String(s) => Err(s),
                other => Err(format!("error status {status} with {}", other.type_name())),
            }
        };
        out.push(VarResult { var, value });
    }
    Ok(())
}

/// Reads one subscription response (variable or context) with its length header.
pub fn read_subscription_response(r: &mut Reader<'_>) -> Result<SubscriptionResponse, DecodeError> {
    let raw = read_command(r)?;
    let mut b = Reader::new(raw.body);
    let response = raw.id;
    let object = b.string()?;
    let out = if is_variable_response(response) {
        let n = usize::from(b.u8()?);
        let mut vars = Vec::with_capacity(n);
        read_var_results(
            &mut b,
            get_domain_of_variable_response(response),
            n,
            &mut vars,
        )?;
        SubscriptionResponse::Variable {
            response,
            object,
            vars,
        }
    } else {
        let domain = b.u8()?;
        let n_vars = usize::from(b.u8()?);
        // Each object carries at least its id length (4 bytes).
        let n_objects = b.count(4, "context objects")?;
        let mut objects = Vec::with_capacity(n_objects);
        for _ in 0..n_objects {
            let id = b.string()?;
            let mut vars = Vec::with_capacity(n_vars);
            read_var_results(&mut b, domain, n_vars, &mut vars)?;
            objects.push((id, vars));
        }
        SubscriptionResponse::Context {
            response,
            object,
            domain,
            objects,
        }
    };
    if !b.is_empty() {
        return Err(b.invalid("trailing bytes in subscription response"));
    }
    Ok(out)
}

/// Parses the reply message body to `requests` (sent together in one message).
///
/// Every status is checked; the first failing one becomes [`TraciError::Sumo`] carrying
/// SUMO's own error text.
pub fn parse_replies(body: &[u8], requests: &[Request]) -> Result<Vec<Reply>, TraciError> {
    let mut r = Reader::new(body);
    let mut out = Vec::with_capacity(requests.len());
    for req in requests {
        let status = read_status(&mut r)?;
        if status.command != req.command.id {
            return Err(TraciError::Protocol(format!(
                "status for command 0x{:02x} arrived where 0x{:02x} was expected",
                status.command, req.command.id
            )));
        }
        match status.result {
            tc::RTYPE_OK => {}
            tc::RTYPE_NOTIMPLEMENTED => {
                return Err(TraciError::NotImplemented {
                    command: req.command.id,
                    message: status.description,
                })
            }
            _ => {
                return Err(TraciError::Sumo {
                    command: req.command.id,
                    message: status.description,
                })
            }
        }
        out.push(parse_one(&mut r, req)?);
    }
    if !r.is_empty() {
        return Err(TraciError::Protocol(format!(
            "{} unexpected byte(s) after the last reply",
            r.remaining()
        )));
    }
    Ok(out)
}

fn parse_one(r: &mut Reader<'_>, req: &Request) -> Result<Reply, TraciError> {
    Ok(match &req.expect {
        Expect::Status => Reply::Ok,
        Expect::Version => {
            let raw = read_command(r)?;
            if raw.id != tc::CMD_GETVERSION {
                return Err(TraciError::Protocol(format!(
                    "getVersion answered with command 0x{:02x}",
                    raw.id
                )));
            }
            let mut b = Reader::new(raw.body);
            let api = b.i32()?;
            let sumo = b.string()?;
            Reply::Version { api, sumo }
        }
        Expect::Value {
            get_cmd,
            var,
            object,
        } => {
            let raw = read_command(r)?;
            let mut b = Reader::new(raw.body);
            let got_var = b.u8()?;
            let got_obj = b.string()?;
            if raw.id != get_cmd.wrapping_add(tc::RESPONSE_OFFSET)
                || got_var != *var
                || got_obj != *object
            {
                return Err(TraciError::Protocol(format!(
                    "answer 0x{:02x}/0x{got_var:02x}/{got_obj:?} to get 0x{get_cmd:02x}/0x{var:02x}/{object:?}",
                    raw.id
                )));
            }
            let v = b.var_value(*get_cmd, *var)?;
            if !b.is_empty() {
                return Err(b.invalid("trailing bytes after value").into());
            }
            Reply::Value(v)
        }
        Expect::Step => {
            let n = r.count(6, "subscription responses")?;
            let mut subs = Vec::with_capacity(n);
            for _ in 0..n {
                subs.push(read_subscription_response(r)?);
            }
            Reply::Step(subs)
        }
        Expect::Subscription {
            sub_cmd,
            object,
            has_vars,
        } => {
            if !has_vars {
                return Ok(Reply::Subscribed(None));
            }
            let s = read_subscription_response(r)?;
            if s.response() != sub_cmd.wrapping_add(tc::RESPONSE_OFFSET) || s.object() != object {
                return Err(TraciError::Protocol(format!(
                    "answer 0x{:02x}/{:?} to subscription 0x{sub_cmd:02x}/{object:?}",
                    s.response(),
                    s.object()
                )));
            }
            Reply::Subscribed(Some(s))
        }
    })
}

// ----- request builders (pure) -----

/// `getVersion`.
pub fn get_version() -> Request {
    Request {
        command: Command::new(tc::CMD_GETVERSION, Vec::new()),
        expect: Expect::Version,
    }
}

/// `simulationStep` to `target` seconds (0 = exactly one step).
pub fn simulation_step(target: f64) -> Request {
    let mut w = Writer::new();
    w.f64(target);
    Request {
        command: Command::new(tc::CMD_SIMSTEP, w.buf),
        expect: Expect::Step,
    }
}

/// `load`: restarts the simulation in the same process with a new command line (without the
/// binary and `--remote-port`).
pub fn load(args: &[String]) -> Request {
    let mut w = Writer::new();
    w.value(&Value::StringList(args.to_vec()));
    Request {
        command: Command::new(tc::CMD_LOAD, w.buf),
        expect: Expect::Status,
    }
}

pub fn close() -> Request {
    Request {
        command: Command::new(tc::CMD_CLOSE, Vec::new()),
        expect: Expect::Status,
    }
}

pub fn set_order(order: i32) -> Request {
    let mut w = Writer::new();
    w.i32(order);
    Request {
        command: Command::new(tc::CMD_SETORDER, w.buf),
        expect: Expect::Status,
    }
}

/// A getter: `var` of `object` in the domain of `get_cmd`, with an optional typed parameter.
pub fn get(get_cmd: u8, var: u8, object: &str, param: Option<&Value>) -> Request {
    let mut w = Writer::new();
    w.u8(var).string(object);
    if let Some(p) = param {
        w.value(p);
    }
    Request {
        command: Command::new(get_cmd, w.buf),
        expect: Expect::Value {
            get_cmd,
            var,
            object: object.to_owned(),
        },
    }
}

/// A setter: `var` of `object` in the domain of `set_cmd` to the typed `value`.
pub fn set(set_cmd: u8, var: u8, object: &str, value: &Value) -> Request {
    let mut w = Writer::new();
    w.u8(var).string(object).value(value);
    Request {
        command: Command::new(set_cmd, w.buf),
        expect: Expect::Status,
    }
}

/// A variable subscription; `params` pairs a variable with its typed parameter
/// (e.g. `VAR_LEADER` with a look-ahead distance).
pub fn subscribe(
    sub_cmd: u8,
    object: &str,
    vars: &[u8],
    params: &[(u8, Value)],
    begin: f64,
    end: f64,
) -> Request {
    let mut w = Writer::new();
    w.f64(begin).f64(end).string(object);
    w.u8(u8::try_from(vars.len()).unwrap_or(u8::MAX));
    for v in vars.iter().take(255) {
        w.u8(*v);
        if let Some((_, p)) = params.iter().find(|(pv, _)| pv == v) {
            w.value(p);
        }
    }
    Request {
        command: Command::new(sub_cmd, w.buf),
        expect: Expect::Subscription {
            sub_cmd,
            object: object.to_owned(),
            has_vars: !vars.is_empty(),
        },
    }
}

/// A context subscription around `object`: every object of `domain` (a get command id) within
/// `range` metres, with `vars` of each.
pub fn subscribe_context(
    sub_cmd: u8,
    object: &str,
    domain: u8,
    range: f64,
    vars: &[u8],
    begin: f64,
    end: f64,
) -> Request {
    let mut w = Writer::new();
    w.f64(begin).f64(end).string(object).u8(domain).f64(range);
    w.u8(u8::try_from(vars.len()).unwrap_or(u8::MAX));
    for v in vars.iter().take(255) {
        w.u8(*v);
    }
    Request {
        command: Command::new(sub_cmd, w.buf),
        expect: Expect::Subscription {
            sub_cmd,
            object: object.to_owned(),
            has_vars: !vars.is_empty(),
        },
    }
}

/// Context-subscription filters; they apply to the context subscription made just before.
#[derive(Debug, Clone, PartialEq)]
pub enum Filter {
    /// Only these lane offsets relative to the ego (0 = its lane, +1 = left, -1 = right).
    Lanes(Vec<i8>),
    NoOpposite,
    Downstream(f64),
    Upstream(f64),
    /// Only the nearest leader and follower on each lane.
    LeadFollow,
    LateralDistance(f64),
}

pub fn add_filter(filter: &Filter) -> Request {
    let mut w = Writer::new();
    match filter {
        Filter::Lanes(lanes) => {
            let mut uniq: Vec<i8> = Vec::new();
            for l in lanes {
                if !uniq.contains(l) {
                    uniq.push(*l);
                }
            }
            w.u8(tc::FILTER_TYPE_LANES)
                .u8(u8::try_from(uniq.len()).unwrap_or(u8::MAX));
            for l in uniq.iter().take(255) {
                w.u8(*l as u8);
            }
        }
        Filter::NoOpposite => {
            w.u8(tc::FILTER_TYPE_NOOPPOSITE);
        }
        Filter::Downstream(d) => {
            w.u8(tc::FILTER_TYPE_DOWNSTREAM_DIST)
                .value(&Value::Double(*d));
        }
        Filter::Upstream(d) => {
            w.u8(tc::FILTER_TYPE_UPSTREAM_DIST)
                .value(&Value::Double(*d));
        }
        Filter::LeadFollow => {
            w.u8(tc::FILTER_TYPE_LEAD_FOLLOW);
        }
        Filter::LateralDistance(d) => {
            w.u8(tc::FILTER_TYPE_LATERAL_DIST).value(&Value::Double(*d));
        }
    }
    Request {
        command: Command::new(tc::CMD_ADD_SUBSCRIPTION_FILTER, w.buf),
        expect: Expect::Status,
    }
}
