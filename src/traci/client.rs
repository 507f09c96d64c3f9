//! The typed TraCI client: the handshake, and one method per command the harness needs.
//!
//! Every method builds its request with the pure builders of [`super::protocol`], sends it
//! over a [`Connection`], and checks the reply. [`Client::batch`] sends several requests in
//! one TCP message.

use std::net::SocketAddr;
use std::time::Duration;

use super::codec::Value;
use super::connection::Connection;
use super::constants as tc;
use super::error::{Result, TraciError};
use super::protocol::{self, Filter, Reply, Request, SubscriptionResponse};

/// What SUMO said about itself in the handshake.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Version {
    pub api: i32,
    pub sumo: String,
}

/// One entry of `simulation.getCollisions`.
#[derive(Debug, Clone, PartialEq)]
pub struct Collision {
    pub collider: String,
    pub victim: String,
    pub collider_type: String,
    pub victim_type: String,
    pub collider_speed: f64,
    pub victim_speed: f64,
    /// SUMO's collision kind: "collision" (rear-end), "frontal", "side", "swap", "crossing", ...
    pub kind: String,
    pub lane: String,
    pub pos: f64,
}

/// How a vehicle enters (`vehicle.add`); strings as SUMO's `depart*` attributes take them.
#[derive(Debug, Clone, PartialEq)]
pub struct VehicleSpec {
    pub route: String,
    pub vtype: String,
    pub depart: String,
    pub depart_lane: String,
    pub depart_pos: String,
    pub depart_speed: String,
}

#[derive(Debug)]
pub struct Client {
    conn: Connection,
    version: Version,
}

impl Client {
    /// Connects to a SUMO listening on `addr` and performs the `getVersion` handshake.
    pub async fn connect(
        addr: SocketAddr,
        connect_timeout: Duration,
        io_timeout: Duration,
    ) -> Result<Self> {
        let conn = Connection::connect(addr, connect_timeout, io_timeout).await?;
        Self::handshake(conn).await
    }

    /// Performs the handshake on an established connection; refuses APIs older than 20 and
    /// warns on newer ones than we know.
    pub async fn handshake(conn: Connection) -> Result<Self> {
        let mut c = Client {
            conn,
            version: Version {
                api: 0,
                sumo: String::new(),
            },
        };
        let version = match c.request(protocol::get_version()).await? {
            Reply::Version { api, sumo } => Version { api, sumo },
            other => return Err(unexpected_reply("getVersion", &other)),
        };
        check_api_version(&version)?;
        c.version = version;
        Ok(c)
    }

    pub fn version(&self) -> &Version {
        &self.version
    }

    pub fn set_io_timeout(&mut self, t: Duration) {
        self.conn.set_io_timeout(t);
    }

    /// Our end and SUMO's end of the connection.
    pub fn socket_addrs(&self) -> std::io::Result<(SocketAddr, SocketAddr)> {
        self.conn.addrs()
    }

    /// Sends one request and returns its parsed reply.
    pub async fn request(&mut self, req: Request) -> Result<Reply> {
        let body = self.conn.roundtrip(std::iter::once(&req.command)).await?;
        let mut replies = protocol::parse_replies(body, std::slice::from_ref(&req))?;
        replies
            .pop()
            .ok_or_else(|| TraciError::Protocol("empty reply".into()))
    }

    /// Sends all `requests` in one TCP message and returns their replies in order.
    pub async fn batch(&mut self, requests: &[Request]) -> Result<Vec<Reply>> {
        if requests.is_empty() {
            return Ok(Vec::new());
        }
        let body = self
            .conn
            .roundtrip(requests.iter().map(|r| &r.command))
            .await?;
        protocol::parse_replies(body, requests)
    }

    async fn ok(&mut self, req: Request) -> Result<()> {
        match self.request(req).await? {
            Reply::Ok => Ok(()),
            other => Err(unexpected_reply("a set command", &other)),
        }
    }

    /// A getter's value.
    pub async fn get(
        &mut self,
        get_cmd: u8,
        var: u8,
        object: &str,
        param: Option<&Value>,
    ) -> Result<Value> {
        match self
            .request(protocol::get(get_cmd, var, object, param))
            .await?
        {
            Reply::Value(v) => Ok(v),
            other => Err(unexpected_reply("a getter", &other)),
        }
    }

    async fn get_f64(&mut self, get_cmd: u8, var: u8, object: &str) -> Result<f64> {
        let v = self.get(get_cmd, var, object, None).await?;
        v.as_f64()
            .ok_or_else(|| type_error(var, object, "double", &v))
    }

    async fn get_i32(&mut self, get_cmd: u8, var: u8, object: &str) -> Result<i32> {
        let v = self.get(get_cmd, var, object, None).await?;
        v.as_i32().ok_or_else(|| type_error(var, object, "int", &v))
    }

    async fn get_string(&mut self, get_cmd: u8, var: u8, object: &str) -> Result<String> {
        match self.get(get_cmd, var, object, None).await? {
            Value::String(s) => Ok(s),
            v => Err(type_error(var, object, "string", &v)),
        }
    }

    async fn get_strings(&mut self, get_cmd: u8, var: u8, object: &str) -> Result<Vec<String>> {
        match self.get(get_cmd, var, object, None).await? {
            Value::StringList(s) => Ok(s),
            v => Err(type_error(var, object, "string list", &v)),
        }
    }

    // ----- control -----

    /// Advances to `target` seconds (0: exactly one step) and returns subscription results.
    pub async fn simulation_step(&mut self, target: f64) -> Result<Vec<SubscriptionResponse>> {
        match self.request(protocol::simulation_step(target)).await? {
            Reply::Step(s) => Ok(s),
            other => Err(unexpected_reply("simulationStep", &other)),
        }
    }

    /// Restarts the simulation with a new command line (same process, same connection).
    pub async fn load(&mut self, args: &[String]) -> Result<()> {
        self.ok(protocol::load(args)).await
    }

    pub async fn set_order(&mut self, order: i32) -> Result<()> {
        self.ok(protocol::set_order(order)).await
    }

    /// Asks SUMO to end the simulation and close the connection.
    pub async fn close(mut self) -> Result<()> {
        self.ok(protocol::close()).await
    }

    // ----- simulation -----

    pub async fn time(&mut self) -> Result<f64> {
        self.get_f64(tc::CMD_GET_SIM_VARIABLE, tc::VAR_TIME, "")
            .await
    }

    pub async fn delta_t(&mut self) -> Result<f64> {
        self.get_f64(tc::CMD_GET_SIM_VARIABLE, tc::VAR_DELTA_T, "")
            .await
    }

    pub async fn departed_ids(&mut self) -> Result<Vec<String>> {
        self.get_strings(tc::CMD_GET_SIM_VARIABLE, tc::VAR_DEPARTED_VEHICLES_IDS, "")
            .await
    }

    pub async fn arrived_ids(&mut self) -> Result<Vec<String>> {
        self.get_strings(tc::CMD_GET_SIM_VARIABLE, tc::VAR_ARRIVED_VEHICLES_IDS, "")
            .await
    }

    pub async fn colliding_ids(&mut self) -> Result<Vec<String>> {
        self.get_strings(tc::CMD_GET_SIM_VARIABLE, tc::VAR_COLLIDING_VEHICLES_IDS, "")
            .await
    }

    pub async fn teleport_starting_ids(&mut self) -> Result<Vec<String>> {
        self.get_strings(
            tc::CMD_GET_SIM_VARIABLE,
            tc::VAR_TELEPORT_STARTING_VEHICLES_IDS,
            "",
        )
        .await
    }

    pub async fn min_expected_vehicles(&mut self) -> Result<i32> {
        self.get_i32(tc::CMD_GET_SIM_VARIABLE, tc::VAR_MIN_EXPECTED_VEHICLES, "")
            .await
    }

    pub async fn collisions(&mut self) -> Result<Vec<Collision>> {
        let v = self
            .get(tc::CMD_GET_SIM_VARIABLE, tc::VAR_COLLISIONS, "", None)
            .await?;
        parse_collisions(&v)
    }

    pub async fn save_state(&mut self, file: &str) -> Result<()> {
        self.ok(protocol::set(
            tc::CMD_SET_SIM_VARIABLE,
            tc::CMD_SAVE_SIMSTATE,
            "",
            &Value::String(file.to_owned()),
        ))
        .await
    }

    pub async fn load_state(&mut self, file: &str) -> Result<()> {
        self.ok(protocol::set(
            tc::CMD_SET_SIM_VARIABLE,
            tc::CMD_LOAD_SIMSTATE,
            "",
            &Value::String(file.to_owned()),
        ))
        .await
    }

    // ----- routes, lanes, edges -----

    pub async fn route_add(&mut self, id: &str, edges: &[String]) -> Result<()> {
        self.ok(protocol::set(
            tc::CMD_SET_ROUTE_VARIABLE,
            tc::ROUTE_ADD,
            id,
            &Value::StringList(edges.to_vec()),
        ))
        .await
    }

    pub async fn route_ids(&mut self) -> Result<Vec<String>> {
        self.get_strings(tc::CMD_GET_ROUTE_VARIABLE, tc::TRACI_ID_LIST, "")
            .await
    }

    pub async fn lane_length(&mut self, lane: &str) -> Result<f64> {
        self.get_f64(tc::CMD_GET_LANE_VARIABLE, tc::VAR_LENGTH, lane)
            .await
    }

    pub async fn lane_max_speed(&mut self, lane: &str) -> Result<f64> {
        self.get_f64(tc::CMD_GET_LANE_VARIABLE, tc::VAR_MAXSPEED, lane)
            .await
    }

    pub async fn edge_lane_count(&mut self, edge: &str) -> Result<i32> {
        self.get_i32(tc::CMD_GET_EDGE_VARIABLE, tc::VAR_LANE_INDEX, edge)
            .await
    }

    // ----- vehicle getters -----

    pub async fn vehicle_ids(&mut self) -> Result<Vec<String>> {
        self.get_strings(tc::CMD_GET_VEHICLE_VARIABLE, tc::TRACI_ID_LIST, "")
            .await
    }

    pub async fn vehicle_speed(&mut self, id: &str) -> Result<f64> {
        self.get_f64(tc::CMD_GET_VEHICLE_VARIABLE, tc::VAR_SPEED, id)
            .await
    }

    pub async fn vehicle_lane_index(&mut self, id: &str) -> Result<i32> {
        self.get_i32(tc::CMD_GET_VEHICLE_VARIABLE, tc::VAR_LANE_INDEX, id)
            .await
    }

    pub async fn vehicle_lane_id(&mut self, id: &str) -> Result<String> {
        self.get_string(tc::CMD_GET_VEHICLE_VARIABLE, tc::VAR_LANE_ID, id)
            .await
    }

    pub async fn vehicle_road_id(&mut self, id: &str) -> Result<String> {
        self.get_string(tc::CMD_GET_VEHICLE_VARIABLE, tc::VAR_ROAD_ID, id)
            .await
    }

    pub async fn vehicle_lane_position(&mut self, id: &str) -> Result<f64> {
        self.get_f64(tc::CMD_GET_VEHICLE_VARIABLE, tc::VAR_LANEPOSITION, id)
            .await
    }

    pub async fn vehicle_position(&mut self, id: &str) -> Result<(f64, f64)> {
        match self
            .get(tc::CMD_GET_VEHICLE_VARIABLE, tc::VAR_POSITION, id, None)
            .await?
        {
            Value::Position2D { x, y } => Ok((x, y)),
            v => Err(type_error(tc::VAR_POSITION, id, "2D position", &v)),
        }
    }

    pub async fn vehicle_angle(&mut self, id: &str) -> Result<f64> {
        self.get_f64(tc::CMD_GET_VEHICLE_VARIABLE, tc::VAR_ANGLE, id)
            .await
    }

    pub async fn vehicle_length(&mut self, id: &str) -> Result<f64> {
        self.get_f64(tc::CMD_GET_VEHICLE_VARIABLE, tc::VAR_LENGTH, id)
            .await
    }

    /// The leader within `dist` metres and the gap to it (SUMO: front minus minGap to the
    /// leader's back), or `None` when there is none.
    pub async fn vehicle_leader(&mut self, id: &str, dist: f64) -> Result<Option<(String, f64)>> {
        let v = self
            .get(
                tc::CMD_GET_VEHICLE_VARIABLE,
                tc::VAR_LEADER,
                id,
                Some(&Value::Double(dist)),
            )
            .await?;
        parse_leader(&v, id)
    }

    /// `vehicle.getNeighbors(id, mode)`: bit 0 right (else left), bit 1 leaders (else
    /// followers), bit 2 blocking only.
    pub async fn vehicle_neighbors(&mut self, id: &str, mode: u8) -> Result<Vec<(String, f64)>> {
        match self
            .get(
                tc::CMD_GET_VEHICLE_VARIABLE,
                tc::VAR_NEIGHBORS,
                id,
                Some(&Value::UByte(mode)),
            )
            .await?
        {
            Value::IdDistList(v) => Ok(v),
            v => Err(type_error(tc::VAR_NEIGHBORS, id, "(id, distance) list", &v)),
        }
    }

    // ----- vehicle setters -----

    fn vset(var: u8, id: &str, value: Value) -> Request {
        protocol::set(tc::CMD_SET_VEHICLE_VARIABLE, var, id, &value)
    }

    pub async fn vehicle_add(&mut self, id: &str, spec: &VehicleSpec) -> Result<()> {
        self.ok(add_vehicle_request(id, spec)).await
    }

    pub async fn vehicle_change_lane(&mut self, id: &str, lane: i8, duration: f64) -> Result<()> {
        self.ok(change_lane_request(id, lane, duration)).await
    }

    pub async fn vehicle_set_speed(&mut self, id: &str, speed: f64) -> Result<()> {
        self.ok(Self::vset(tc::VAR_SPEED, id, Value::Double(speed)))
            .await
    }

    pub async fn vehicle_slow_down(&mut self, id: &str, speed: f64, duration: f64) -> Result<()> {
        self.ok(Self::vset(
            tc::CMD_SLOWDOWN,
            id,
            Value::Compound(vec![Value::Double(speed), Value::Double(duration)]),
        ))
        .await
    }

    pub async fn vehicle_set_speed_mode(&mut self, id: &str, mode: i32) -> Result<()> {
        self.ok(Self::vset(tc::VAR_SPEEDSETMODE, id, Value::Int(mode)))
            .await
    }

    pub async fn vehicle_set_lane_change_mode(&mut self, id: &str, mode: i32) -> Result<()> {
        self.ok(Self::vset(tc::VAR_LANECHANGE_MODE, id, Value::Int(mode)))
            .await
    }

    pub async fn vehicle_move_to(&mut self, id: &str, lane: &str, pos: f64) -> Result<()> {
        self.ok(Self::vset(
            tc::VAR_MOVE_TO,
            id,
            Value::Compound(vec![
                Value::String(lane.to_owned()),
                Value::Double(pos),
                Value::Int(tc::MOVE_AUTOMATIC),
            ]),
        ))
        .await
    }

    pub async fn vehicle_remove(&mut self, id: &str) -> Result<()> {
        self.ok(Self::vset(
            tc::REMOVE,
            id,
            Value::Byte(tc::REMOVE_VAPORIZED),
        ))
        .await
    }

    pub async fn vehicle_set_color(&mut self, id: &str, rgba: (u8, u8, u8, u8)) -> Result<()> {
        let (r, g, b, a) = rgba;
        self.ok(Self::vset(tc::VAR_COLOR, id, Value::Color { r, g, b, a }))
            .await
    }

    // ----- subscriptions -----

    /// Subscribes to `vars` of vehicle `id`; results arrive with every `simulation_step`.
    pub async fn subscribe_vehicle(
        &mut self,
        id: &str,
        vars: &[u8],
        params: &[(u8, Value)],
    ) -> Result<Option<SubscriptionResponse>> {
        match self
            .request(protocol::subscribe(
                tc::CMD_SUBSCRIBE_VEHICLE_VARIABLE,
                id,
                vars,
                params,
                tc::INVALID_DOUBLE_VALUE,
                tc::INVALID_DOUBLE_VALUE,
            ))
            .await?
        {
            Reply::Subscribed(s) => Ok(s),
            other => Err(unexpected_reply("subscribe", &other)),
        }
    }

    /// Subscribes to `vars` of every vehicle within `range` of vehicle `id`, narrowed by
    /// `filters`; the initial results are returned when SUMO sends them.
    pub async fn subscribe_vehicle_context(
        &mut self,
        id: &str,
        range: f64,
        vars: &[u8],
        filters: &[Filter],
    ) -> Result<Option<SubscriptionResponse>> {
        let mut reqs = Vec::with_capacity(1 + filters.len());
        reqs.push(protocol::subscribe_context(
            tc::CMD_SUBSCRIBE_VEHICLE_CONTEXT,
            id,
            tc::CMD_GET_VEHICLE_VARIABLE,
            range,
            vars,
            tc::INVALID_DOUBLE_VALUE,
            tc::INVALID_DOUBLE_VALUE,
        ));
        reqs.extend(filters.iter().map(protocol::add_filter));
        let mut replies = self.batch(&reqs).await?.into_iter();
        match replies.next() {
            Some(Reply::Subscribed(s)) => Ok(s),
            Some(other) => Err(unexpected_reply("subscribeContext", &other)),
            None => Err(TraciError::Protocol("no reply to subscribeContext".into())),
        }
    }
}

pub fn add_vehicle_request(id: &str, spec: &VehicleSpec) -> Request {
    let s = |v: &str| Value::String(v.to_owned());
    protocol::set(
        tc::CMD_SET_VEHICLE_VARIABLE,
        tc::ADD_FULL,
        id,
        &Value::Compound(vec![
            s(&spec.route),
            s(&spec.vtype),
            s(&spec.depart),
            s(&spec.depart_lane),
            s(&spec.depart_pos),
            s(&spec.depart_speed),
            s("current"),
            s("max"),
            s("current"),
            s(""),
            s(""),
            s(""),
            Value::Int(0),
            Value::Int(0),
        ]),
    )
}

pub fn change_lane_request(id: &str, lane: i8, duration: f64) -> Request {
    protocol::set(
        tc::CMD_SET_VEHICLE_VARIABLE,
        tc::CMD_CHANGELANE,
        id,
        &Value::Compound(vec![Value::Byte(lane), Value::Double(duration)]),
    )
}

pub fn check_api_version(v: &Version) -> Result<()> {
    if v.api < tc::MIN_API_VERSION {
        return Err(TraciError::UnsupportedVersion {
            api: v.api,
            sumo: v.sumo.clone(),
            min: tc::MIN_API_VERSION,
        });
    }
    if v.api > tc::MAX_KNOWN_API_VERSION {
        tracing::warn!(
            api = v.api,
            sumo = %v.sumo,
            "SUMO speaks a newer TraCI API than this client was tested with ({}); continuing",
            tc::MAX_KNOWN_API_VERSION
        );
    }
    Ok(())
}

/// `VAR_LEADER`'s compound (id, gap); SUMO returns an empty id when there is no leader.
pub fn parse_leader(v: &Value, id: &str) -> Result<Option<(String, f64)>> {
    match v {
        Value::Compound(items) => match items.as_slice() {
            [Value::String(l), Value::Double(d)] => Ok((!l.is_empty()).then(|| (l.clone(), *d))),
            _ => Err(type_error(
                tc::VAR_LEADER,
                id,
                "compound(string, double)",
                v,
            )),
        },
        _ => Err(type_error(
            tc::VAR_LEADER,
            id,
            "compound(string, double)",
            v,
        )),
    }
}

/// `VAR_COLLISIONS`: a compound of `1 + 9 n` items (the count, then 9 fields per collision).
pub fn parse_collisions(v: &Value) -> Result<Vec<Collision>> {
    let bad = || type_error(tc::VAR_COLLISIONS, "", "collision compound", v);
    let Value::Compound(items) = v else {
        return Err(bad());
    };
    let Some((Value::Int(n), rest)) = items.split_first() else {
        return Err(bad());
    };
    let n = usize::try_from(*n).map_err(|_| bad())?;
    if rest.len() != n * 9 {
        return Err(bad());
    }
    rest.chunks_exact(9)
        .map(|c| match c {
            [Value::String(collider), Value::String(victim), Value::String(ct), Value::String(vt), Value::Double(cs), Value::Double(vs), Value::String(kind), Value::String(lane), Value::Double(pos)] => {
                Ok(Collision {
                    collider: collider.clone(),
                    victim: victim.clone(),
                    collider_type: ct.clone(),
                    victim_type: vt.clone(),
                    collider_speed: *cs,
                    victim_speed: *vs,
                    kind: kind.clone(),
                    lane: lane.clone(),
                    pos: *pos,
                })
            }
            _ => Err(bad()),
        })
        .collect()
}

fn type_error(var: u8, object: &str, expected: &'static str, got: &Value) -> TraciError {
    TraciError::UnexpectedType {
        what: format!("variable 0x{var:02x} of {object:?}"),
        expected,
        got: got.type_name().to_owned(),
    }
}

fn unexpected_reply(what: &str, got: &Reply) -> TraciError {
    TraciError::Protocol(format!("unexpected reply to {what}: {got:?}"))
}
