//! A SUMO session for one scenario: launch with a seed, warm up the traffic, insert the ego,
//! subscribe to it and its surroundings, and a short scripted drive that records what the ego
//! saw. The environment of the agents builds on the same pieces.

use std::path::Path;
use std::time::Duration;

use serde::Serialize;

use crate::provision::SumoInstall;
use crate::scenario::{EgoStart, Scenario};
use crate::traci::constants as tc;
use crate::traci::{
    launch, Client, LaunchError, LaunchOptions, SubscriptionResponse, SumoProcess, TraciError,
    Value, VehicleSpec,
};

pub const EGO_ID: &str = "ego";
pub const EGO_ROUTE_ID: &str = "ego_route";
/// Radius of the context subscription around the ego, metres.
pub const CONTEXT_RANGE: f64 = 200.0;
/// How far ahead the ego subscription looks for its leader, metres.
pub const LEADER_LOOKAHEAD: f64 = 200.0;

#[derive(Debug, thiserror::Error)]
pub enum DriveError {
    #[error(transparent)]
    Launch(#[from] LaunchError),
    #[error(transparent)]
    Traci(#[from] TraciError),
    #[error("the ego could not enter {edge} lane {lane} at {pos} m within {waited_s} s of simulated time")]
    EgoNotInserted {
        edge: String,
        lane: u32,
        pos: f64,
        waited_s: f64,
    },
    #[error("bad subscription result: {0}")]
    Subscription(String),
}

/// Which start of the ego file to use.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, clap::ValueEnum, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum EgoStartKind {
    #[default]
    Main,
    Ramp,
}

/// Launch options for `sumo` (or `sumo-gui`) of this installation on `sumocfg`, with its
/// `SUMO_HOME` set so SUMO finds its XML schemas.
pub fn launch_options(sumo: &SumoInstall, sumocfg: &Path, gui: bool) -> LaunchOptions {
    let binary = if gui { sumo.sumo_gui() } else { sumo.sumo() };
    let mut opts = LaunchOptions::new(binary, sumocfg);
    opts.gui = gui;
    if let Some(home) = &sumo.home {
        opts.env.push(("SUMO_HOME".into(), home.clone()));
    }
    opts
}

/// A running simulation of a scenario.
pub struct Session {
    pub client: Client,
    pub process: SumoProcess,
    pub step_length: f64,
}

impl Session {
    /// Starts SUMO on the scenario with `seed`.
    pub async fn start(
        sumo: &SumoInstall,
        scenario: &Scenario,
        seed: u64,
        gui: bool,
    ) -> Result<Session, DriveError> {
        let mut opts = launch_options(sumo, &scenario.sumocfg, gui);
        opts.seed = seed;
        let (process, client) = launch(&opts).await?;
        Ok(Session {
            client,
            process,
            step_length: scenario.step_length,
        })
    }

    /// Advances the simulation to `t` seconds in one call (no subscriptions are read).
    pub async fn run_until(&mut self, t: f64) -> Result<(), DriveError> {
        self.client.simulation_step(t).await?;
        Ok(())
    }

    /// Adds the ego and steps until SUMO has inserted it; returns the time it entered.
    pub async fn insert_ego(
        &mut self,
        start: &EgoStart,
        max_wait_s: f64,
    ) -> Result<f64, DriveError> {
        self.client.route_add(EGO_ROUTE_ID, &start.route).await?;
        let spec = VehicleSpec {
            route: EGO_ROUTE_ID.into(),
            vtype: "ego".into(),
            depart: "now".into(),
            depart_lane: start.depart_lane.to_string(),
            depart_pos: format!("{}", start.depart_pos),
            depart_speed: format!("{}", start.depart_speed),
        };
        self.client.vehicle_add(EGO_ID, &spec).await?;
        let t0 = self.client.time().await?;
        loop {
            self.client.simulation_step(0.0).await?;
            if self
                .client
                .departed_ids()
                .await?
                .iter()
                .any(|v| v == EGO_ID)
            {
                return self.client.time().await.map_err(Into::into);
            }
            let t = self.client.time().await?;
            if t - t0 > max_wait_s {
                return Err(DriveError::EgoNotInserted {
                    edge: start.route[0].clone(),
                    lane: start.depart_lane,
                    pos: start.depart_pos,
                    waited_s: max_wait_s,
                });
            }
        }
    }

    /// Subscribes to the ego's state and to every vehicle within [`CONTEXT_RANGE`].
    pub async fn subscribe_ego(&mut self) -> Result<(), DriveError> {
        self.client
            .subscribe_vehicle(
                EGO_ID,
                &EGO_VARS,
                &[(tc::VAR_LEADER, Value::Double(LEADER_LOOKAHEAD))],
            )
            .await?;
        self.client
            .subscribe_vehicle_context(EGO_ID, CONTEXT_RANGE, &CONTEXT_VARS, &[])
            .await?;
        Ok(())
    }

    /// Ends the simulation cleanly and reaps the process.
    pub async fn close(self) {
        let Session {
            client, process, ..
        } = self;
        let _ = client.close().await;
        process.shutdown(Duration::from_secs(2));
    }
}

/// Variables of the ego subscription, in this order.
pub const EGO_VARS: [u8; 7] = [
    tc::VAR_SPEED,
    tc::VAR_LANE_INDEX,
    tc::VAR_LANEPOSITION,
    tc::VAR_POSITION,
    tc::VAR_ROAD_ID,
    tc::VAR_ANGLE,
    tc::VAR_LEADER,
];
/// Variables of every neighbour in the context subscription.
pub const CONTEXT_VARS: [u8; 5] = [
    tc::VAR_SPEED,
    tc::VAR_LANE_INDEX,
    tc::VAR_LANEPOSITION,
    tc::VAR_POSITION,
    tc::VAR_ROAD_ID,
];

/// The ego as one step's subscription results describe it.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct EgoView {
    pub time: f64,
    pub speed: f64,
    pub lane: i32,
    pub road: String,
    pub lane_pos: f64,
    pub x: f64,
    pub y: f64,
    pub angle: f64,
    pub leader: Option<String>,
    pub leader_gap: Option<f64>,
    /// Other vehicles within [`CONTEXT_RANGE`].
    pub nearby: usize,
    pub neighbours: Vec<Neighbour>,
}

#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Neighbour {
    pub id: String,
    pub speed: f64,
    pub lane: i32,
    pub road: String,
    pub lane_pos: f64,
    pub x: f64,
    pub y: f64,
}

fn var(vars: &[crate::traci::VarResult], id: u8) -> Result<&Value, DriveError> {
    let r = vars
        .iter()
        .find(|v| v.var == id)
        .ok_or_else(|| DriveError::Subscription(format!("variable 0x{id:02x} missing")))?;
    r.value
        .as_ref()
        .map_err(|e| DriveError::Subscription(format!("variable 0x{id:02x}: {e}")))
}

fn f(vars: &[crate::traci::VarResult], id: u8) -> Result<f64, DriveError> {
    var(vars, id)?
        .as_f64()
        .ok_or_else(|| DriveError::Subscription(format!("variable 0x{id:02x} is not a number")))
}

fn i(vars: &[crate::traci::VarResult], id: u8) -> Result<i32, DriveError> {
    var(vars, id)?
        .as_i32()
        .ok_or_else(|| DriveError::Subscription(format!("variable 0x{id:02x} is not an int")))
}

fn s(vars: &[crate::traci::VarResult], id: u8) -> Result<String, DriveError> {
    var(vars, id)?
        .as_str()
        .map(str::to_owned)
        .ok_or_else(|| DriveError::Subscription(format!("variable 0x{id:02x} is not a string")))
}

fn xy(vars: &[crate::traci::VarResult], id: u8) -> Result<(f64, f64), DriveError> {
    match var(vars, id)? {
        Value::Position2D { x, y } => Ok((*x, *y)),
        v => Err(DriveError::Subscription(format!(
            "variable 0x{id:02x} is a {}, not a position",
            v.type_name()
        ))),
    }
}

/// Builds the ego's view from one step's subscription results; `None` when the ego is gone.
pub fn ego_view(time: f64, subs: &[SubscriptionResponse]) -> Result<Option<EgoView>, DriveError> {
    let mut view = None;
    let mut neighbours = Vec::new();
    for sub in subs {
        match sub {
            SubscriptionResponse::Variable { object, vars, .. } if object == EGO_ID => {
                let (x, y) = xy(vars, tc::VAR_POSITION)?;
                let leader =
                    crate::traci::client::parse_leader(var(vars, tc::VAR_LEADER)?, EGO_ID)?;
                view = Some(EgoView {
                    time,
                    speed: f(vars, tc::VAR_SPEED)?,
                    lane: i(vars, tc::VAR_LANE_INDEX)?,
                    road: s(vars, tc::VAR_ROAD_ID)?,
                    lane_pos: f(vars, tc::VAR_LANEPOSITION)?,
                    x,
                    y,
                    angle: f(vars, tc::VAR_ANGLE)?,
                    leader_gap: leader.as_ref().map(|l| l.1),
                    leader: leader.map(|l| l.0),
                    nearby: 0,
                    neighbours: Vec::new(),
                });
            }
            SubscriptionResponse::Context {
                object, objects, ..
            } if object == EGO_ID => {
                for (id, vars) in objects {
                    if id == EGO_ID {
                        continue;
                    }
                    let (x, y) = xy(vars, tc::VAR_POSITION)?;
                    neighbours.push(Neighbour {
                        id: id.clone(),
                        speed: f(vars, tc::VAR_SPEED)?,
                        lane: i(vars, tc::VAR_LANE_INDEX)?,
                        road: s(vars, tc::VAR_ROAD_ID)?,
                        lane_pos: f(vars, tc::VAR_LANEPOSITION)?,
                        x,
                        y,
                    });
                }
            }
            _ => {}
        }
    }
    Ok(view.map(|mut v| {
        v.nearby = neighbours.len();
        v.neighbours = neighbours;
        v
    }))
}

/// The scripted drive of the main job (until the agents exist): keep 25 m/s, change one lane
/// left after 5 s and back after 15 s, record what the ego saw once per second.
#[derive(Debug, Clone, Serialize)]
pub struct DriveReport {
    pub scenario: String,
    pub seed: u64,
    pub sumo_version: String,
    pub traci_api: i32,
    pub ego_start: EgoStartKind,
    pub ego_entered_at: f64,
    pub ended: &'static str,
    pub views: Vec<EgoView>,
}

pub async fn scripted_drive(
    sumo: &SumoInstall,
    scenario: &Scenario,
    seed: u64,
    start_kind: EgoStartKind,
    gui: bool,
    mut on_second: impl FnMut(&EgoView),
) -> Result<DriveReport, DriveError> {
    let start = match start_kind {
        EgoStartKind::Main => scenario.ego.ego.main_start(),
        EgoStartKind::Ramp => scenario.ego.ego.ramp.clone().ok_or_else(|| {
            DriveError::Subscription(format!(
                "{} has no [ego.ramp] section",
                scenario.ego_file.display()
            ))
        })?,
    };
    let mut session = Session::start(sumo, scenario, seed, gui).await?;
    let api = session.client.version().api;
    session.run_until(scenario.ego.episode.warmup_s).await?;
    let entered = session.insert_ego(&start, 30.0).await?;
    // The scripted ego holds 25 m/s and changes lanes only when told, with SUMO's safety
    // checks on (512: no autonomous changes, collision avoidance and safe gaps kept).
    session
        .client
        .vehicle_set_lane_change_mode(EGO_ID, 512)
        .await?;
    session.client.vehicle_set_speed(EGO_ID, 25.0).await?;
    session.subscribe_ego().await?;
    let substeps = scenario.substeps_per_second();
    let seconds = scenario.ego.episode.duration_s.ceil() as u32;
    let mut views: Vec<EgoView> = Vec::new();
    let mut ended = "time_limit";
    'outer: for second in 0..seconds {
        let delta = match second {
            5 => 1,
            15 => -1,
            _ => 0,
        };
        if delta != 0 {
            if let Some(v) = views.last() {
                let lanes = scenario.net.edges.get(&v.road).map_or(1, |e| e.lanes) as i32;
                let target = (v.lane + delta).clamp(0, lanes - 1);
                if target != v.lane {
                    session
                        .client
                        .vehicle_change_lane(EGO_ID, target as i8, 3.0)
                        .await?;
                }
            }
        }
        let mut last = None;
        for _ in 0..substeps {
            let subs = session.client.simulation_step(0.0).await?;
            let t = session.client.time().await?;
            match ego_view(t, &subs)? {
                Some(v) => last = Some(v),
                None => {
                    ended = "ego_left";
                    break 'outer;
                }
            }
        }
        if let Some(v) = last {
            on_second(&v);
            views.push(v);
        }
    }
    session.close().await;
    Ok(DriveReport {
        scenario: scenario.name.clone(),
        seed,
        sumo_version: sumo.version.clone(),
        traci_api: api,
        ego_start: start_kind,
        ego_entered_at: entered,
        ended,
        views,
    })
}

/// Writes `run.json` and `drive.csv` into `dir`.
pub fn write_report(dir: &Path, report: &DriveReport) -> std::io::Result<()> {
    std::fs::create_dir_all(dir)?;
    let json = serde_json::to_string_pretty(report).map_err(std::io::Error::other)?;
    crate::fsutil::write_atomic(&dir.join("run.json"), json.as_bytes())?;
    let mut csv = String::from("time,speed,lane,road,lane_pos,x,y,leader,leader_gap,nearby\n");
    for v in &report.views {
        csv.push_str(&format!(
            "{:.1},{:.3},{},{},{:.3},{:.3},{:.3},{},{},{}\n",
            v.time,
            v.speed,
            v.lane,
            v.road,
            v.lane_pos,
            v.x,
            v.y,
            v.leader.as_deref().unwrap_or(""),
            v.leader_gap.map(|g| format!("{g:.3}")).unwrap_or_default(),
            v.nearby
        ));
    }
    crate::fsutil::write_atomic(&dir.join("drive.csv"), csv.as_bytes())
}
