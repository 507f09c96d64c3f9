//! The TraCI backend: a `sumo` child driven over our tokio client. One step is one round trip:
//! `simulationStep` carries the results of three subscriptions (simulation, ego, and the
//! ego's surroundings), so the environment never polls getters in the hot path.

use std::path::Path;
use std::time::Duration;

use tokio::runtime::Runtime;

use super::{
    Collision, EgoState, Frame, Occupant, Result, SimError, SimInfo, Simulator, VehicleInsert,
    VehicleState, EGO_ID,
};
use crate::provision::SumoInstall;
use crate::traci::client::{parse_collisions, VehicleSpec};
use crate::traci::constants as tc;
use crate::traci::protocol::{self, Reply};
use crate::traci::{
    launch, Client, LaunchOptions, SubscriptionResponse, SumoProcess, Value, VarResult,
};

/// Ego variables, in the order [`parse_ego`] reads them (the libsumo backend subscribes the
/// same).
pub(crate) const EGO_VARS: [u8; 8] = [
    tc::VAR_SPEED,
    tc::VAR_POSITION,
    tc::VAR_ANGLE,
    tc::VAR_LENGTH,
    tc::VAR_LANE_INDEX,
    tc::VAR_ROAD_ID,
    tc::VAR_LANEPOSITION,
    tc::VAR_LANEPOSITION_LAT,
];
/// Neighbour variables, in the order [`parse_neighbour`] reads them.
pub(crate) const CONTEXT_VARS: [u8; 7] = [
    tc::VAR_SPEED,
    tc::VAR_POSITION,
    tc::VAR_ANGLE,
    tc::VAR_LENGTH,
    tc::VAR_LANE_INDEX,
    tc::VAR_ROAD_ID,
    tc::VAR_ALLOWED_SPEED,
];
const SIM_VARS: [u8; 5] = [
    tc::VAR_TIME,
    tc::VAR_COLLISIONS,
    tc::VAR_TELEPORT_STARTING_VEHICLES_IDS,
    tc::VAR_ARRIVED_VEHICLES_IDS,
    tc::VAR_DEPARTED_VEHICLES_IDS,
];

/// Runs one client call to completion on the backend's runtime.
macro_rules! call {
    ($self:ident, |$c:ident| $e:expr) => {{
        let $c = $self
            .client
            .as_mut()
            .ok_or_else(|| SimError::Other("the TraCI connection is closed".into()))?;
        tracing::trace!(target: "traci_calls", "{}", stringify!($e));
        match $self.rt.block_on($e) {
            Ok(v) => v,
            Err(e) => return Err($self.explain(e)),
        }
    }};
}

/// Launch options for `sumo` (or `sumo-gui`) of this installation on `sumocfg`, with its
/// `SUMO_HOME` set so SUMO finds its XML schemas.
pub fn launch_options(sumo: &SumoInstall, sumocfg: &Path, gui: bool) -> LaunchOptions {
    let binary = if gui { sumo.sumo_gui() } else { sumo.sumo() };
    let mut opts = LaunchOptions::new(binary, sumocfg);
    opts.gui = gui;
    if let Some(home) = &sumo.home {
        opts.env.push(("SUMO_HOME".into(), home.clone()));
        // A geo-referenced network (an OpenStreetMap import) makes PROJ look for its
        // database; SUMO's wheel ships one, which PROJ does not find on its own and says so
        // at every start, filling sumo.log.
        let proj = home.join("data").join("proj");
        if proj.join("proj.db").is_file() && std::env::var_os("PROJ_DATA").is_none() {
            opts.env.push(("PROJ_DATA".into(), proj.clone()));
            opts.env.push(("PROJ_LIB".into(), proj));
        }
    }
    opts
}

/// [`launch_options`] for a scenario, with its traffic's SUMO options last.
pub fn scenario_options(
    sumo: &SumoInstall,
    scenario: &crate::scenario::Scenario,
    gui: bool,
) -> LaunchOptions {
    let mut opts = launch_options(sumo, &scenario.sumocfg, gui);
    opts.extra_args.extend(scenario.sumo_args.iter().cloned());
    if let Err(e) = scenario.redirect_outputs(&mut opts.extra_args) {
        tracing::warn!(
            "{}: its output files stay where it names them: {e}",
            scenario.name
        );
    }
    opts.close_on_drop = !(scenario.outputs.is_empty() && scenario.detector_files.is_empty());
    opts
}

pub struct TraciSim {
    rt: Runtime,
    client: Option<Client>,
    process: SumoProcess,
    opts: LaunchOptions,
    info: SimInfo,
    time: f64,
    /// The range of the ego's context subscription while the ego is watched.
    watching: Option<f64>,
    /// A context window (see `step_reading`) is registered in SUMO until the next step.
    context_open: bool,
    /// The ego is in the simulation or queued for insertion, as far as the last frames tell.
    /// SUMO 1.15 closes the connection after answering a command with an error, so nothing
    /// is sent about an ego that SUMO already removed.
    ego_in_sim: bool,
    /// Routes known to exist since the last (re)load, so insertion attempts do not ask SUMO
    /// for the route list every time.
    routes: std::collections::HashSet<String>,
}

impl TraciSim {
    /// Starts `sumo` (or `sumo-gui`) of `sumo` on a scenario.
    pub fn for_scenario(
        sumo: &SumoInstall,
        scenario: &crate::scenario::Scenario,
        seed: u64,
        gui: bool,
    ) -> Result<TraciSim> {
        let mut opts = scenario_options(sumo, scenario, gui);
        opts.seed = seed;
        Self::start(sumo, opts)
    }

    /// Starts SUMO with explicit launch options.
    pub fn start(sumo: &SumoInstall, opts: LaunchOptions) -> Result<TraciSim> {
        let rt = tokio::runtime::Builder::new_current_thread()
            .enable_all()
            .build()
            .map_err(|e| SimError::Other(format!("cannot start the async runtime: {e}")))?;
        let (process, client) = rt.block_on(launch(&opts))?;
        let mut sim = TraciSim {
            info: SimInfo {
                backend: super::Backend::Traci.name(),
                sumo_version: sumo.version.clone(),
                api_version: client.version().api,
                step_length: 0.0,
            },
            rt,
            client: Some(client),
            process,
            opts,
            time: 0.0,
            watching: None,
            context_open: false,
            ego_in_sim: false,
            routes: std::collections::HashSet::new(),
        };
        sim.info.step_length = call!(sim, |c| c.delta_t());
        sim.subscribe_simulation()?;
        Ok(sim)
    }

    /// The child process (tests kill it or check it is reaped).
    pub fn process(&mut self) -> &mut SumoProcess {
        &mut self.process
    }

    /// A lost connection usually means SUMO died; its last words say why.
    fn explain(&mut self, e: crate::traci::TraciError) -> SimError {
        use crate::traci::TraciError as E;
        if matches!(e, E::Closed | E::Io { .. } | E::Timeout { .. }) {
            std::thread::sleep(Duration::from_millis(50));
            let tail = self.process.stderr_tail();
            if !tail.is_empty() {
                return SimError::Died { error: e, tail };
            }
        }
        SimError::Traci(e)
    }

    fn batch(&mut self, reqs: &[protocol::Request]) -> Result<Vec<Reply>> {
        Ok(call!(self, |c| c.batch(reqs)))
    }

    fn subscribe_simulation(&mut self) -> Result<()> {
        let req = protocol::subscribe(
            tc::CMD_SUBSCRIBE_SIM_VARIABLE,
            "",
            &SIM_VARS,
            &[],
            tc::INVALID_DOUBLE_VALUE,
            tc::INVALID_DOUBLE_VALUE,
        );
        self.batch(&[req])?;
        Ok(())
    }

    fn refresh_time(&mut self) -> Result<()> {
        self.time = call!(self, |c| c.time());
        Ok(())
    }

    /// Ends the simulation and reaps the process.
    pub fn close(mut self) {
        self.end_gracefully(Duration::from_secs(2));
    }

    /// Sends SUMO the close command (within `timeout`) and waits as long for it to exit, so that
    /// it writes and closes its output files; dropping the process then kills what is left.
    fn end_gracefully(&mut self, timeout: Duration) {
        if let Some(c) = self.client.take() {
            let _ = self
                .rt
                .block_on(async { tokio::time::timeout(timeout, c.close()).await });
        }
        let deadline = std::time::Instant::now() + timeout;
        while self.process.is_running() && std::time::Instant::now() < deadline {
            std::thread::sleep(Duration::from_millis(5));
        }
    }
}

impl Drop for TraciSim {
    /// A scenario that writes output files (its `.sumocfg`'s or its detectors') gets them
    /// complete: SUMO is closed, not killed. Others are killed at once, as before.
    fn drop(&mut self) {
        if self.opts.close_on_drop {
            self.end_gracefully(Duration::from_secs(5));
        }
    }
}

fn vehicle_set(var: u8, id: &str, value: Value) -> protocol::Request {
    protocol::set(tc::CMD_SET_VEHICLE_VARIABLE, var, id, &value)
}

/// Speed mode and lane-change mode of a vehicle, in one message.
fn modes(id: &str, speed_mode: i32, lane_change_mode: i32) -> [protocol::Request; 2] {
    [
        vehicle_set(tc::VAR_SPEEDSETMODE, id, Value::Int(speed_mode)),
        vehicle_set(tc::VAR_LANECHANGE_MODE, id, Value::Int(lane_change_mode)),
    ]
}

fn var<'a>(vars: &'a [VarResult], i: usize, what: &str) -> Result<&'a Value> {
    let r = vars
        .get(i)
        .ok_or_else(|| SimError::Subscription(format!("{what}: variable {i} missing")))?;
    r.value
        .as_ref()
        .map_err(|e| SimError::Subscription(format!("{what}: variable 0x{:02x}: {e}", r.var)))
}

fn num(vars: &[VarResult], i: usize, what: &str) -> Result<f64> {
    var(vars, i, what)?
        .as_f64()
        .ok_or_else(|| SimError::Subscription(format!("{what}: variable {i} is not a number")))
}

fn int(vars: &[VarResult], i: usize, what: &str) -> Result<i32> {
    var(vars, i, what)?
        .as_i32()
        .ok_or_else(|| SimError::Subscription(format!("{what}: variable {i} is not an integer")))
}

fn text(vars: &[VarResult], i: usize, what: &str) -> Result<String> {
    var(vars, i, what)?
        .as_str()
        .map(str::to_owned)
        .ok_or_else(|| SimError::Subscription(format!("{what}: variable {i} is not a string")))
}

fn pos(vars: &[VarResult], i: usize, what: &str) -> Result<(f64, f64)> {
    match var(vars, i, what)? {
        Value::Position2D { x, y } => Ok((*x, *y)),
        v => Err(SimError::Subscription(format!(
            "{what}: variable {i} is a {}, not a position",
            v.type_name()
        ))),
    }
}

fn strings(vars: &[VarResult], i: usize, what: &str) -> Result<Vec<String>> {
    match var(vars, i, what)? {
        Value::StringList(l) => Ok(l.clone()),
        v => Err(SimError::Subscription(format!(
            "{what}: variable {i} is a {}, not a string list",
            v.type_name()
        ))),
    }
}

fn parse_ego(vars: &[VarResult]) -> Result<EgoState> {
    let (x, y) = pos(vars, 1, "ego")?;
    Ok(EgoState {
        speed: num(vars, 0, "ego")?,
        x,
        y,
        angle: num(vars, 2, "ego")?,
        length: num(vars, 3, "ego")?,
        lane: int(vars, 4, "ego")?,
        road: text(vars, 5, "ego")?,
        lane_pos: num(vars, 6, "ego")?,
        lane_pos_lat: num(vars, 7, "ego")?,
    })
}

fn parse_neighbour(id: &str, vars: &[VarResult]) -> Result<VehicleState> {
    let (x, y) = pos(vars, 1, id)?;
    Ok(VehicleState {
        id: id.to_owned(),
        speed: num(vars, 0, id)?,
        x,
        y,
        angle: num(vars, 2, id)?,
        length: num(vars, 3, id)?,
        lane: int(vars, 4, id)?,
        road: text(vars, 5, id)?,
        allowed_speed: num(vars, 6, id)?,
    })
}

/// Assembles a frame from one step's subscription responses.
pub fn frame_from(subs: &[SubscriptionResponse], time: f64) -> Result<Frame> {
    let mut f = Frame {
        time,
        ..Frame::default()
    };
    for s in subs {
        match s {
            SubscriptionResponse::Variable { response, vars, .. }
                if *response == tc::CMD_SUBSCRIBE_SIM_VARIABLE + tc::RESPONSE_OFFSET =>
            {
                f.time = num(vars, 0, "simulation")?;
                f.collisions = parse_collisions(var(vars, 1, "simulation")?)?
                    .into_iter()
                    .map(|c| Collision {
                        collider: c.collider,
                        victim: c.victim,
                        kind: c.kind,
                        lane: c.lane,
                    })
                    .collect();
                f.teleported = strings(vars, 2, "simulation")?;
                f.arrived = strings(vars, 3, "simulation")?;
                f.departed = strings(vars, 4, "simulation")?;
            }
            SubscriptionResponse::Variable { object, vars, .. } if object == EGO_ID => {
                f.ego = Some(parse_ego(vars)?);
            }
            SubscriptionResponse::Context {
                object, objects, ..
            } if object == EGO_ID => {
                f.neighbours.reserve(objects.len());
                for (id, vars) in objects {
                    if id != EGO_ID {
                        f.neighbours.push(parse_neighbour(id, vars)?);
                    }
                }
            }
            _ => {}
        }
    }
    Ok(f)
}

impl Simulator for TraciSim {
    fn info(&self) -> &SimInfo {
        &self.info
    }

    fn time(&self) -> f64 {
        self.time
    }

    fn restart(&mut self, seed: u64) -> Result<()> {
        self.opts.seed = seed;
        let args = self.opts.args();
        call!(self, |c| c.load(&args));
        self.forget_ego();
        self.routes.clear();
        self.subscribe_simulation()?;
        self.refresh_time()
    }

    fn run_until(&mut self, t: f64) -> Result<()> {
        call!(self, |c| c.simulation_step(t));
        self.refresh_time()
    }

    fn lane_occupants(&mut self, lane_id: &str) -> Result<Vec<Occupant>> {
        let ids = match self
            .batch(&[protocol::get(
                tc::CMD_GET_LANE_VARIABLE,
                tc::LAST_STEP_VEHICLE_ID_LIST,
                lane_id,
                None,
            )])?
            .pop()
        {
            Some(Reply::Value(Value::StringList(ids))) => ids,
            other => {
                return Err(SimError::Other(format!(
                    "lane {lane_id}: unexpected vehicle list {other:?}"
                )))
            }
        };
        if ids.is_empty() {
            return Ok(Vec::new());
        }
        let mut reqs = Vec::with_capacity(ids.len() * 3);
        for id in &ids {
            for v in [tc::VAR_LANEPOSITION, tc::VAR_LENGTH, tc::VAR_SPEED] {
                reqs.push(protocol::get(tc::CMD_GET_VEHICLE_VARIABLE, v, id, None));
            }
        }
        let replies = self.batch(&reqs)?;
        let numv = |r: &Reply| match r {
            Reply::Value(v) => v.as_f64(),
            _ => None,
        };
        ids.into_iter()
            .zip(replies.chunks_exact(3))
            .map(|(id, r)| match (numv(&r[0]), numv(&r[1]), numv(&r[2])) {
                (Some(pos), Some(length), Some(speed)) => Ok(Occupant {
                    id,
                    pos,
                    length,
                    speed,
                }),
                _ => Err(SimError::Other(format!(
                    "lane {lane_id}: bad state of {id}"
                ))),
            })
            .collect()
    }

    fn add_vehicle(&mut self, spec: &VehicleInsert) -> Result<()> {
        let route_id = format!("route_{}", spec.id);
        // A route id cannot be redefined; a vehicle's route is the same every episode.
        if !self.routes.contains(&route_id) {
            let exists = call!(self, |c| c.route_ids())
                .iter()
                .any(|r| *r == route_id);
            if !exists {
                call!(self, |c| c.route_add(&route_id, &spec.route));
            }
            self.routes.insert(route_id.clone());
        }
        let v = VehicleSpec {
            route: route_id,
            vtype: spec.vtype.clone(),
            depart: "now".into(),
            depart_lane: spec.lane.to_string(),
            depart_pos: format!("{}", spec.pos),
            depart_speed: format!("{}", spec.speed),
        };
        let added = match self.client.as_mut() {
            Some(c) => self.rt.block_on(c.vehicle_add(&spec.id, &v)),
            None => Err(crate::traci::TraciError::Closed),
        };
        match added {
            Ok(()) => {}
            // SUMO 1.15 removes a vehicle (a collision's, or ours) only in the next step; the
            // new one goes in after it. 1.28 removes at once and never gets here.
            Err(crate::traci::TraciError::Sumo { message, .. })
                if message.contains("already exists") =>
            {
                self.step_reading(false)?;
                call!(self, |c| c.vehicle_add(&spec.id, &v));
            }
            Err(e) => return Err(self.explain(e)),
        }
        if spec.id == EGO_ID {
            self.ego_in_sim = true;
        }
        Ok(())
    }

    fn hold_speed(&mut self, id: &str, speed: f64) -> Result<()> {
        let [a, b] = modes(id, 0, 0);
        self.batch(&[a, b, vehicle_set(tc::VAR_SPEED, id, Value::Double(speed))])?;
        Ok(())
    }

    fn vehicle_state(&mut self, id: &str) -> Result<Option<VehicleState>> {
        let ids = call!(self, |c| c.vehicle_ids());
        if !ids.iter().any(|v| v == id) {
            return Ok(None);
        }
        let reqs: Vec<_> = CONTEXT_VARS
            .iter()
            .map(|v| protocol::get(tc::CMD_GET_VEHICLE_VARIABLE, *v, id, None))
            .collect();
        let vars: Vec<VarResult> = self
            .batch(&reqs)?
            .into_iter()
            .zip(CONTEXT_VARS)
            .map(|(r, var)| VarResult {
                var,
                value: match r {
                    Reply::Value(v) => Ok(v),
                    other => Err(format!("{other:?}")),
                },
            })
            .collect();
        parse_neighbour(id, &vars).map(Some)
    }

    fn remove_vehicle(&mut self, id: &str) -> Result<()> {
        if id == EGO_ID {
            let gone = |sim: &mut TraciSim| {
                sim.forget_ego();
                Err(SimError::Refused(
                    "the ego is not in the simulation (SUMO removed it)".into(),
                ))
            };
            if !self.ego_in_sim {
                return gone(self);
            }
            // A watched ego can be on its way out after a collision (SUMO 1.15 still reports
            // it in that step), and an unsubscription SUMO cannot match is an error. A
            // queued, unwatched ego is not in the list but is removed all the same.
            if self.watching.is_some()
                && !call!(self, |c| c.vehicle_ids()).iter().any(|v| v == EGO_ID)
            {
                return gone(self);
            }
            // SUMO 1.28 quits ("Vehicle 'ego' is not known") on the next step after a
            // vehicle with a context subscription is removed over TraCI, so the
            // subscriptions go first.
            let mut unsubscribe = Vec::new();
            if let (true, Some(range)) = (self.context_open, self.watching) {
                unsubscribe.push(protocol::subscribe_context(
                    tc::CMD_SUBSCRIBE_VEHICLE_CONTEXT,
                    EGO_ID,
                    tc::CMD_GET_VEHICLE_VARIABLE,
                    range,
                    &[],
                    tc::INVALID_DOUBLE_VALUE,
                    tc::INVALID_DOUBLE_VALUE,
                ));
            }
            if self.watching.is_some() {
                unsubscribe.push(protocol::subscribe(
                    tc::CMD_SUBSCRIBE_VEHICLE_VARIABLE,
                    EGO_ID,
                    &[],
                    &[],
                    tc::INVALID_DOUBLE_VALUE,
                    tc::INVALID_DOUBLE_VALUE,
                ));
            }
            self.watching = None;
            self.context_open = false;
            if !unsubscribe.is_empty() {
                self.batch(&unsubscribe)?;
            }
        }
        call!(self, |c| c.vehicle_remove(id));
        if id == EGO_ID {
            self.ego_in_sim = false;
        }
        Ok(())
    }

    fn watch_ego(&mut self, range: f64) -> Result<Frame> {
        // The context subscription runs now (SUMO answers a new subscription at once) and is
        // then renewed, for one step at a time, on the steps whose frame is read: see
        // `step_reading`.
        let reqs = [
            protocol::subscribe(
                tc::CMD_SUBSCRIBE_VEHICLE_VARIABLE,
                EGO_ID,
                &EGO_VARS,
                &[],
                tc::INVALID_DOUBLE_VALUE,
                tc::INVALID_DOUBLE_VALUE,
            ),
            context_window(range, self.time, self.time),
        ];
        let replies = self.batch(&reqs)?;
        self.watching = Some(range);
        self.context_open = true;
        let subs: Vec<SubscriptionResponse> = replies
            .into_iter()
            .filter_map(|r| match r {
                Reply::Subscribed(s) => s,
                _ => None,
            })
            .collect();
        let mut f = frame_from(&subs, self.time)?;
        f.time = self.time;
        Ok(f)
    }

    fn set_ego_modes(&mut self, speed_mode: i32, lane_change_mode: i32) -> Result<()> {
        self.batch(&modes(EGO_ID, speed_mode, lane_change_mode))?;
        Ok(())
    }

    fn set_ego_speed(&mut self, speed: f64) -> Result<()> {
        call!(self, |c| c.vehicle_set_speed(EGO_ID, speed));
        Ok(())
    }

    fn change_ego_lane(&mut self, lane: u8, duration: f64) -> Result<()> {
        let lane = i8::try_from(lane).unwrap_or(i8::MAX);
        call!(self, |c| c.vehicle_change_lane(EGO_ID, lane, duration));
        Ok(())
    }

    fn gui_follow(&mut self, id: &str) -> Result<()> {
        if !self.opts.gui {
            return Err(SimError::Other("this SUMO runs without its GUI".into()));
        }
        let magenta = Value::Color {
            r: 255,
            g: 0,
            b: 255,
            a: 255,
        };
        let view = "View #0";
        self.batch(&[
            vehicle_set(tc::VAR_COLOR, id, magenta),
            protocol::set(
                tc::CMD_SET_GUI_VARIABLE,
                tc::VAR_TRACK_VEHICLE,
                view,
                &Value::String(id.into()),
            ),
            protocol::set(
                tc::CMD_SET_GUI_VARIABLE,
                tc::VAR_VIEW_ZOOM,
                view,
                &Value::Double(400.0),
            ),
        ])?;
        Ok(())
    }

    fn finish(&mut self) -> Result<()> {
        // SUMO writes and closes its outputs after the close command; a kill would cut them.
        self.end_gracefully(Duration::from_secs(10));
        Ok(())
    }

    fn step(&mut self) -> Result<Frame> {
        self.step_reading(true)
    }

    fn advance(&mut self, n: u32) -> Result<(u32, Frame)> {
        let mut ran = 0;
        loop {
            ran += 1;
            let last = ran >= n;
            let f = self.step_reading(last)?;
            if last || super::ends_ego_step(&f) {
                return Ok((ran, f));
            }
        }
    }
}

/// The ego's context subscription for the steps from `begin` to `end` only (SUMO drops it
/// after `end`).
fn context_window(range: f64, begin: f64, end: f64) -> protocol::Request {
    protocol::subscribe_context(
        tc::CMD_SUBSCRIBE_VEHICLE_CONTEXT,
        EGO_ID,
        tc::CMD_GET_VEHICLE_VARIABLE,
        range,
        &CONTEXT_VARS,
        begin,
        end,
    )
}

impl TraciSim {
    /// No ego as far as this side knows: not watched, no context window, nothing to remove.
    fn forget_ego(&mut self) {
        self.watching = None;
        self.context_open = false;
        self.ego_in_sim = false;
    }

    /// One step; with `context`, the ego's neighbours come with it. A context subscription
    /// kept for every step costs SUMO a search and a result per vehicle on each of them (about
    /// 15 % of a highway step, plus encoding and decoding), while frames are read once per
    /// policy step; so it is renewed for just the next step, in the same message as the step.
    /// SUMO also answers the renewal at once, which is thrown away: two evaluations per policy
    /// step instead of ten.
    fn step_reading(&mut self, context: bool) -> Result<Frame> {
        let dt = self.info.step_length;
        let next = self.time + dt;
        let subs = if let (true, Some(range)) = (context, self.watching) {
            let reqs = [
                context_window(range, next - dt / 2.0, next + dt / 2.0),
                protocol::simulation_step(0.0),
            ];
            self.batch(&reqs)?
                .into_iter()
                .find_map(|r| match r {
                    Reply::Step(s) => Some(s),
                    _ => None,
                })
                .ok_or_else(|| SimError::Subscription("simulationStep sent no step reply".into()))?
        } else {
            call!(self, |c| c.simulation_step(0.0))
        };
        let f = frame_from(&subs, next)?;
        self.time = f.time;
        if self.watching.is_some() {
            // SUMO drops every subscription of a vehicle that leaves.
            self.ego_in_sim = f.ego.is_some();
            self.context_open = context && self.ego_in_sim;
        }
        Ok(f)
    }
}
